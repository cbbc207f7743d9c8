"""The one check of the actions given to kpbench's envs and vector envs."""

from __future__ import annotations

from typing import Any

import numpy as np

from kpbench.errors import InvalidActionError


def check_action(action: Any, shape: tuple[int, ...], task_id: str) -> np.ndarray:
    """``action`` as an array, once it is numeric, of ``shape`` and finite; else raises
    ``InvalidActionError`` naming ``task_id``. The dtype is kept: float32 and float64 alike, as
    dm_control casts into ``ctrl``."""
    action = np.asarray(action)
    if action.dtype.kind not in "fiu":
        raise InvalidActionError(f"{task_id}: action {action!r} is not an array of numbers")
    if action.shape != shape:
        raise InvalidActionError(f"{task_id}: action has shape {action.shape}, expected {shape}")
    if not np.isfinite(action).all():
        raise InvalidActionError(f"{task_id}: action contains NaN or infinite values: {action}")
    return action
