"""The ``pixels`` observation: the RGB frame from the tracking camera."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from gymnasium import spaces

from kpbench.observations.base import ObservationProvider, StepView

if TYPE_CHECKING:
    from kpbench.robot import Sizes
    from kpbench.spec import TaskSpec


class Pixels(ObservationProvider):
    """The RGB frame from the tracking camera, (height, width, 3) uint8."""

    name = "pixels"
    needs_frame = True

    @classmethod
    def space_for(cls, task: TaskSpec, sizes: Sizes) -> spaces.Box:
        return spaces.Box(0, 255, sizes.frame, np.uint8)

    def observe(self, view: StepView) -> np.ndarray:
        return view.frame
