"""kpbench: which state should a policy learn from: joint angles, true keypoints, or keypoints
learned from pixels? Tasks on dm_control's cheetah and walker, as Gymnasium envs.

>>> import kpbench
>>> env = kpbench.make("walker-true-kp")
>>> observation, info = env.reset(seed=0)

Importing kpbench makes every task id a Gymnasium id (at once if Gymnasium is imported, else the
moment it is: kpbench.gym_registration) and imports nothing heavy itself: the registry, the
env, MuJoCo and dm_control load on the first use of a name that needs them (``kpbench.make``,
``kpbench.make_vec``, ...), and the subpackages (``kpbench.software``, ``kpbench.datasets``, ...)
on their first attribute access (PEP 562). So ``kpbench --version`` answers at once, and
``import kpbench, json; json.dumps(kpbench.software.versions())`` works as written.
"""

# The GL back-end must be chosen before mujoco or dm_control is imported.
from kpbench import glbackend  # noqa: F401  isort: skip

import importlib
from typing import TYPE_CHECKING, Any

from kpbench import errors, gym_registration
from kpbench.spec import TaskSpec
from kpbench.version import __version__

if TYPE_CHECKING:
    from kpbench.aligned import AlignedEnv, make_aligned
    from kpbench.env import KeypointEnv, make
    from kpbench.registry import list_tasks, observation_shape, spec
    from kpbench.vector import make_vec

del globals()["spec"]  # the submodule kpbench.spec, imported above; ``kpbench.spec`` is the function
# Every id becomes a Gymnasium id now if Gymnasium is imported, else as soon as it is: the registry
# (NumPy, Gymnasium) is not needed for ``kpbench --version``.
gym_registration.install()

# Public name -> the module that defines it, imported on first access.
_LAZY = {
    "list_tasks": "kpbench.registry",
    "observation_shape": "kpbench.registry",
    "spec": "kpbench.registry",
    "AlignedEnv": "kpbench.aligned",
    "make_aligned": "kpbench.aligned",
    "KeypointEnv": "kpbench.env",
    "make": "kpbench.env",
    "make_vec": "kpbench.vector",
}
# Subpackages and modules reachable as attributes of ``kpbench`` without importing them first.
_SUBMODULES = ("datasets", "detector", "observations", "registry", "rl", "scoring", "software", "tasks")


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # looked up once
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY, *_SUBMODULES})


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
