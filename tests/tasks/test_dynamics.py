"""The dynamics, pinned: a fixed action sequence from a fixed start must give the states and
rewards recorded in ``dynamics.json``. A MuJoCo or dm_control release that changes the physics
fails here, before it can silently change every score; such a change needs a new task version
(README, Versioning), not a quiet lock refresh. Re-record after that with
``.venv/bin/python -m tests.tasks.test_dynamics``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import kpbench
from kpbench import software

RECORD = Path(__file__).with_name("dynamics.json")
STEPS = 200
# Float noise from another CPU grows in a chaotic rollout, but stays far below this; a change of
# the physics (a solver default, a contact parameter) moves the state by orders of magnitude more.
TOLERANCE = 1e-4


def rollout(domain: str) -> dict:
    env = kpbench.make(f"{domain}-joints", render_mode=None)
    try:
        env.reset(seed=0)
        actions = np.random.default_rng(0).uniform(-1, 1, (STEPS, env.action_space.shape[0]))
        rewards = [env.step(action)[1] for action in actions]
        return {"state": env.unwrapped.robot.state().tolist(), "reward_sum": float(np.sum(rewards))}
    finally:
        env.close()


@pytest.mark.parametrize("domain", ["cheetah", "walker"])
def test_a_fixed_rollout_reaches_the_recorded_state(domain):
    recorded = json.loads(RECORD.read_text())
    expected, got = recorded["domains"][domain], rollout(domain)
    gap = float(np.max(np.abs(np.subtract(got["state"], expected["state"]))))
    reward_gap = abs(got["reward_sum"] - expected["reward_sum"])
    now = software.simulator_label(software.versions())
    then = software.simulator_label(recorded["software"])
    assert gap < TOLERANCE and reward_gap < TOLERANCE * STEPS, (
        f"{domain}'s dynamics changed: state off by {gap:.2e}, reward sum by {reward_gap:.2e} after {STEPS} steps "
        f"({now} now, recorded with {then}); give the tasks a new version before moving to this release"
    )


def record() -> None:
    data = {"software": software.versions(), "steps": STEPS, "domains": {d: rollout(d) for d in ("cheetah", "walker")}}
    RECORD.write_text(json.dumps(data, indent=2) + "\n")
    print(f"recorded {RECORD}")


if __name__ == "__main__":
    record()
