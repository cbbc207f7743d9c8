"""Trained policies as ONNX files, run by onnxruntime: observations (B, D) -> deterministic
actions (B, A), with the task they were trained on in the file's ``kpbench`` metadata.

The model reaches onnxruntime as bytes, never as a path, after ``modelcheck`` has refused
external data and non-standard operators: nothing a file says can make onnxruntime open another
file. Nothing is unpickled and torch is not needed; ``kpbench.rl.policy`` writes these files.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from kpbench.errors import KpbenchError
from kpbench.evaluation.modelcheck import ModelError, check_model


class PolicyError(KpbenchError):
    """A policy file that is missing, not ONNX, refused, or made for another task."""


def read_model(path: str | os.PathLike) -> bytes:
    """The bytes of a policy file; ``PolicyError`` where there is none."""
    path = Path(path)
    if not path.is_file():
        raise PolicyError(f"{path}: no such policy file (expected an .onnx from kpbench train)")
    return path.read_bytes()


class OnnxPolicy:
    """``policy(observations)`` -> deterministic actions, for observations (B, D) or (B, *shape)
    (frames are flattened as the file expects them). The model is run on one observation at a
    time, whatever B: it cannot tell a measurement (30 episodes at once) from ``kpbench evaluate``
    (10) or an audit's re-run (1) by the batch it is given, nor make one episode's actions depend
    on another's; on every reference policy the actions are bit for bit those of one batched
    call. ``model``: the file's bytes, or its path
    (read here, then run from the bytes); ``name`` is what messages call it (default: the path,
    or "policy"); ``threads``: onnxruntime's intra-op threads (0: its default, one per core)."""

    def __init__(self, model: bytes | str | os.PathLike, threads: int = 1, name: str | None = None) -> None:
        import onnxruntime

        self.path = None if isinstance(model, bytes) else Path(model)
        self.name = name or (str(self.path) if self.path is not None else "policy")
        self.model = model if isinstance(model, bytes) else read_model(model)
        try:
            check_model(self.model)
        except ModelError as error:
            raise PolicyError(f"{self.name}: {error}") from None
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        try:
            self.session = onnxruntime.InferenceSession(self.model, options, providers=["CPUExecutionProvider"])
        except Exception as error:  # onnxruntime raises its own exception types for any bad file
            first = str(error).strip().splitlines()[0][:200] if str(error).strip() else type(error).__name__
            raise PolicyError(f"{self.name}: not a readable ONNX policy ({first})") from None
        inputs = self.session.get_inputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 2:
            raise PolicyError(f"{self.name}: expected one input of shape (batch, observation dims)")
        if isinstance(inputs[0].shape[0], int) and inputs[0].shape[0] != 1:
            raise PolicyError(
                f"{self.name}: its input has a fixed batch of {inputs[0].shape[0]}; kpbench runs one observation "
                "at a time: export it with a dynamic batch axis (or a batch of 1)"
            )
        self.input_name = inputs[0].name
        self.observation_dims = inputs[0].shape[1]
        self.metadata: dict[str, Any] = self._metadata(self.session.get_modelmeta().custom_metadata_map.get("kpbench"))

    def _metadata(self, raw: str | None) -> dict[str, Any]:
        """The file's kpbench metadata (empty if none); refuses any that is not a JSON object."""
        try:
            metadata = json.loads(raw) if raw else {}
        except ValueError:
            metadata = None
        if not isinstance(metadata, dict):
            raise PolicyError(
                f"{self.name}: its kpbench metadata is not a JSON object; re-export it with kpbench train"
            )
        return metadata

    @property
    def trained_on(self) -> str | None:
        """The id of the task the metadata says the policy was trained on, if it says one."""
        task = self.metadata.get("task")
        return task.get("id") if isinstance(task, dict) and isinstance(task.get("id"), str) else None

    def check_task(self, task_id: str, observation_dims: int) -> None:
        """Refuses a policy whose input does not fit the task's observations, or whose metadata
        says it was trained on another robot or another observation: a cheetah's joints policy
        takes a walker's 17 joint values too, and would run on them without a word. Another
        background or version of the same robot and observation is what the generalization
        track evaluates, and passes."""
        trained = self.trained_on
        if trained is not None:
            from kpbench import registry
            from kpbench.errors import UnknownTaskError

            try:
                mine, theirs = registry.spec(trained), registry.spec(task_id)
            except UnknownTaskError:  # a task this kpbench does not know: the sizes decide below
                mine = theirs = None
            if mine is not None and (mine.domain, mine.observation) != (theirs.domain, theirs.observation):
                raise PolicyError(
                    f"{self.name}: trained on {trained} ({mine.domain}, {mine.observation}), not on "
                    f"{theirs.domain}'s {theirs.observation}; evaluate it on {mine.domain}-{mine.observation}"
                )
        if isinstance(self.observation_dims, int) and self.observation_dims != observation_dims:
            trained = self.trained_on or "another task"
            task = self.metadata.get("task")
            hint = ""
            if isinstance(task, dict) and task.get("include_confidence"):
                hint = " (it was trained with the keypoint confidences: evaluate with --include-confidence)"
            raise PolicyError(
                f"{self.name}: takes {self.observation_dims}-dim observations (trained on {trained}); "
                f"{task_id} gives {observation_dims}{hint}"
            )

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        observations = np.asarray(observations, dtype=np.float32)
        if observations.ndim == 1 or (observations.ndim == 3 and observations.shape[-1] == 3):
            observations = observations.reshape(1, -1)  # one observation: a vector or a frame
        elif observations.ndim > 2:
            observations = observations.reshape(len(observations), -1)  # a batch of frames
        rows = []
        for row in range(len(observations)):
            actions = self.session.run(None, {self.input_name: observations[row : row + 1]})[0]
            if not isinstance(actions, np.ndarray) or actions.ndim != 2 or len(actions) != 1:
                shape = getattr(actions, "shape", type(actions).__name__)
                raise PolicyError(
                    f"{self.name}: gave actions of shape {shape} for one observation; "
                    "its first output must be (batch, action dims)"
                )
            if rows and actions.shape != rows[0].shape:
                raise PolicyError(
                    f"{self.name}: gave {rows[0].shape[1]} actions for one observation, {actions.shape[1]} for another"
                )
            rows.append(actions)
        if not rows:
            dims = self.session.get_outputs()[0].shape
            return np.zeros((0, dims[-1] if dims and isinstance(dims[-1], int) else 0), dtype=np.float32)
        return np.concatenate(rows)
