"""Observation providers: what a policy sees. One class per observation type, all listed in
``BUILT_IN``; other packages add theirs through the ``kpbench.observations`` entry-point group
(as Gymnasium's plugins do), read once when kpbench is imported, never in place of a built-in
and never allowed to change one (``plugins``; ``KPBENCH_NO_PLUGINS=1`` loads none).

    [project.entry-points."kpbench.observations"]   # in the other package's metadata
    heights = "my_package.heights:Heights"          # an ObservationProvider subclass

Every provider's tasks are declared on every domain and background at version 0, except those
needing weights (``needs_weights``), which exist where the registry pins weights for them.
"""

from __future__ import annotations

import warnings
from types import MappingProxyType

from gymnasium import spaces

from kpbench import gym_registration
from kpbench.observations import plugins
from kpbench.observations.base import ObservationProvider, StepView
from kpbench.observations.learned import LearnedKeypoints
from kpbench.observations.pixels import Pixels
from kpbench.observations.state import Joints, TrueKeypoints
from kpbench.spec import TaskSpec

ENTRY_POINT_GROUP = "kpbench.observations"
NO_PLUGINS = plugins.NO_PLUGINS  # the environment variable that turns plug-ins off
BUILT_IN: tuple[type[ObservationProvider], ...] = (Joints, TrueKeypoints, Pixels, LearnedKeypoints)


def _plugins() -> list[type[ObservationProvider]]:
    # imported first, so that the guard records them before any plug-in can touch them
    from kpbench.observations import graphs, onnx_detector  # noqa: F401

    return plugins.load(ENTRY_POINT_GROUP, ObservationProvider, [provider.name for provider in BUILT_IN])


def _by_name(providers: list[type[ObservationProvider]]) -> MappingProxyType:
    named: dict[str, type[ObservationProvider]] = {}
    for provider in providers:  # built-ins first: a plug-in never replaces one
        if provider.name in named:
            warnings.warn(f"kpbench: observation {provider.name!r} declared twice; {provider!r} skipped", stacklevel=2)
            continue
        named[provider.name] = provider
    return MappingProxyType(named)


#: Observation name -> provider class: the built-ins, then the plug-ins. Read-only.
PROVIDERS = _by_name([*BUILT_IN, *_plugins()])


def observation_space(task: TaskSpec) -> spaces.Box:
    """The observation space of ``task``, from its spec and its model's sizes, without building
    an env (no renderer, no detector)."""
    from kpbench.robot import model_sizes

    return PROVIDERS[task.observation].space_for(task, model_sizes(task))


__all__ = [
    "BUILT_IN",
    "NO_PLUGINS",
    "PROVIDERS",
    "Joints",
    "LearnedKeypoints",
    "ObservationProvider",
    "Pixels",
    "StepView",
    "TrueKeypoints",
    "observation_space",
]

# Gymnasium may have been imported first by this package: the ids were left until it was whole.
gym_registration.settle()
