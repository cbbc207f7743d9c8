"""The versions of the software that can change a score. Every file that holds a score or what
makes one (training results, evaluations, detector cards, dataset attributes, leaderboard
submissions, benchmark JSON) records them under ``"software"``, so that two numbers can be told
comparable or not: MuJoCo releases can change the dynamics, and so every return."""

from __future__ import annotations

from collections.abc import Mapping
from importlib import metadata

from kpbench.version import __version__

# Name as recorded -> the distribution it is read from.
RECORDED = {
    "kpbench": "kpbench",
    "mujoco": "mujoco",
    "dm_control": "dm-control",
    "gymnasium": "gymnasium",
    "torch": "torch",
    "rsl-rl-lib": "rsl-rl-lib",
    "onnxruntime": "onnxruntime",
}
# The ones whose difference makes returns incomparable: the physics.
SIMULATOR = ("mujoco", "dm_control")


def versions() -> dict[str, str | None]:
    """Installed version of each recorded package (None where it is not installed)."""
    found: dict[str, str | None] = {}
    for name, distribution in RECORDED.items():
        try:
            found[name] = metadata.version(distribution)
        except metadata.PackageNotFoundError:
            found[name] = None
    found["kpbench"] = __version__  # the code running, even from an uninstalled checkout
    return found


def simulator_label(software: Mapping[str, object] | None) -> str:
    """``"mujoco 4.0.1, dm_control 1.0.52"``, or ``"not stated"``."""
    if not software:
        return "not stated"
    return ", ".join(f"{name} {software.get(name) or '?'}" for name in SIMULATOR)


def simulator_differences(software: Mapping[str, object] | None, reference: Mapping[str, object]) -> list[str]:
    """The simulator packages whose version in ``software`` is not ``reference``'s, as
    ``"mujoco 3.3.0 (reference 4.0.1)"``; a package not stated counts as different."""
    software = software or {}
    return [
        f"{name} {software.get(name) or 'not stated'} (reference {reference.get(name)})"
        for name in SIMULATOR
        if software.get(name) != reference.get(name)
    ]
