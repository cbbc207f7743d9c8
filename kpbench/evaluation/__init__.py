"""Evaluating ONNX policies, without torch or the training code: the policy runner
(``OnnxPolicy``, with the checks an untrusted file needs), the episode loop (``run_episodes``,
``measure``) and the seed plan (``seeds``). ``kpbench evaluate``, the scoring sandbox's worker,
PPO's evaluations during training and the datasets' policy sources all run policies through it.
"""

from kpbench.evaluation.episodes import Policy, evaluate_onnx, measure, run_episodes, summary
from kpbench.evaluation.modelcheck import ModelError, check_model
from kpbench.evaluation.policy import OnnxPolicy, PolicyError, read_model
from kpbench.evaluation.seeds import (
    EVALUATION_SEED,
    MAX_TRAINING_SEED,
    MEASUREMENT_SEEDS,
    TRAINING_SEED_STRIDE,
    draw_seeds,
)

__all__ = [
    "EVALUATION_SEED",
    "MAX_TRAINING_SEED",
    "MEASUREMENT_SEEDS",
    "TRAINING_SEED_STRIDE",
    "ModelError",
    "OnnxPolicy",
    "Policy",
    "PolicyError",
    "check_model",
    "draw_seeds",
    "evaluate_onnx",
    "measure",
    "read_model",
    "run_episodes",
    "summary",
]
