"""Kept for the callers that import from here (``kpbench.rl.train``, scripts): the episode loop,
the seed plan and ``evaluate_onnx`` live in the torch-free ``kpbench.evaluation``; import them from there."""

from kpbench.evaluation import (
    EVALUATION_SEED,
    MAX_TRAINING_SEED,
    TRAINING_SEED_STRIDE,
    Policy,
    evaluate_onnx,
    run_episodes,
    summary,
)

__all__ = [
    "EVALUATION_SEED",
    "MAX_TRAINING_SEED",
    "TRAINING_SEED_STRIDE",
    "Policy",
    "evaluate_onnx",
    "run_episodes",
    "summary",
]
