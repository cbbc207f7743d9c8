"""kpbench: which state should a policy learn from: joint angles, true keypoints, or keypoints
learned from pixels? Tasks on dm_control's cheetah and walker, as Gymnasium envs.

>>> import kpbench
>>> env = kpbench.make("walker-true-kp")
>>> observation, info = env.reset(seed=0)
"""

# The GL back-end must be chosen before mujoco or dm_control is imported.
from kpbench import glbackend  # noqa: F401  isort: skip

from kpbench import errors
from kpbench.aligned import AlignedEnv, make_aligned
from kpbench.env import KeypointEnv, make
from kpbench.registry import list_tasks, observation_shape, register_with_gymnasium, spec
from kpbench.spec import TaskSpec
from kpbench.vector import make_vec
from kpbench.version import __version__

register_with_gymnasium()

__all__ = [
    "AlignedEnv",
    "KeypointEnv",
    "TaskSpec",
    "__version__",
    "errors",
    "list_tasks",
    "make",
    "make_aligned",
    "make_vec",
    "observation_shape",
    "spec",
]
