"""``TaskSpec``: one benchmark task at one version, as plain data.

Everything that can change a score lives here (physics episode length, what is drawn and how, the
observation, the learned-kp weights); changing any of it is a new task version (``registry``).
This module is the bottom floor: it imports nothing of kpbench.
"""

from __future__ import annotations

import dataclasses
from typing import Any

DEFAULT_BACKGROUND = "black"
GYM_NAMESPACE = "kpbench"
# The leaderboard's training budgets (its tracks); a training run keeps its policy at each.
BUDGETS = {"300k": 300_000, "1M": 1_000_000}


@dataclasses.dataclass(frozen=True, kw_only=True)
class RenderSettings:
    """Everything about a frame that can change a score. ``camera`` is the domain's
    (``Domain.camera``), copied here by the registry so that a spec alone describes its frames."""

    width: int = 128
    height: int = 128
    camera: str
    shadows: bool = False
    multisamples: int = 0
    reflections: bool = False

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        """(height, width, 3): the shape of every RGB frame of these settings."""
        return (self.height, self.width, 3)


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """One benchmark task at one version."""

    domain: str
    observation: str
    background: str
    version: int
    episode_steps: int
    render: RenderSettings
    textured_skybox_face: int
    weights_sha256: str | None = None  # learned-kp: sha256 of the keypoint detector's weights file
    include_confidence: bool = False  # learned-kp: the K confidences follow the velocities

    @property
    def id(self) -> str:
        """Canonical id: the background is left out when it is the default, black."""
        background = "" if self.background == DEFAULT_BACKGROUND else f"-{self.background}"
        return f"{self.domain}-{self.observation}{background}-v{self.version}"

    @property
    def gym_id(self) -> str:
        """The id under which ``gymnasium.make`` knows this task: ``kpbench/<id>``."""
        return f"{GYM_NAMESPACE}/{self.id}"

    def describe(self) -> dict[str, Any]:
        """The spec as plain data, for ``kpbench info`` and for results files."""
        return {"id": self.id, **dataclasses.asdict(self)}
