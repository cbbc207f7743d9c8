"""A new domain is one new module in ``tasks/``: the README's "Adding a domain" example (dm_control's
hopper), dropped into a copy of the package, gives every observation that needs no trained
weights on every background, with nothing else edited."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import kpbench

HOPPER = '''
"""Hopper: dm_control's hopper-hop dynamics and reward, seen from its tracking camera."""

from dm_control.suite import common
from dm_control.suite import hopper as suite_hopper

from kpbench.domain import Domain, Keypoint


def model_and_assets():
    return suite_hopper.get_model_and_assets()[0], dict(common.ASSETS)


DOMAIN = Domain(
    name="hopper",
    suite_task="hop",
    control_timestep=0.02,
    episode_steps=1000,
    camera="cam0",
    floor_geom="floor",
    joint_positions=("rootz", "rooty", "waist", "hip", "knee", "ankle"),
    keypoints=(
        Keypoint("head", "torso", (0.0, 0.0, 0.2)),
        Keypoint("waist", "pelvis"),
        Keypoint("hip", "thigh"),
        Keypoint("knee", "calf"),
        Keypoint("ankle", "foot"),
    ),
    pose_root_ranges={"rootx": (0.0, 5.0), "rootz": (-0.2, 0.0), "rooty": (-0.3, 0.3)},
    model_and_assets=model_and_assets,
    physics_from_xml=suite_hopper.Physics.from_xml_string,
    make_task=lambda random: suite_hopper.Hopper(hopping=True, random=random),
)
'''

CHECK = """
import numpy as np
import kpbench

ids = [t for t in kpbench.list_tasks() if t.startswith("hopper-")]
assert len(ids) == 3 * 4, ids  # joints, true-kp, pixels on 4 backgrounds; learned-kp waits for weights
for task_id in ("hopper-joints", "hopper-true-kp-textured", "hopper-pixels"):
    env = kpbench.make(task_id)
    observation, info = env.reset(seed=0)
    for _ in range(5):
        observation, reward, *_ = env.step(np.zeros(env.action_space.shape))
    assert env.observation_space.contains(observation), task_id
    assert env.observation_space.shape == kpbench.observation_shape(task_id)
    assert info["keypoints_2d"].shape == (5, 2) and env.action_space.shape == (4,)
    env.close()
print("hopper ok", len(ids))
"""


def _copy_of_kpbench(folder: Path) -> Path:
    """kpbench as the wheel lays it out (tasks/ inside the package), its shipped weights linked."""
    source = Path(kpbench.__file__).parent
    shipped = source / "observations" / "shipped"
    shutil.copytree(source, folder / "kpbench", ignore=shutil.ignore_patterns("shipped", "__pycache__", "tasks"))
    (folder / "kpbench" / "observations" / "shipped").symlink_to(shipped)
    shutil.copytree(
        Path(kpbench.tasks.__file__).parent, folder / "kpbench" / "tasks", ignore=shutil.ignore_patterns("__pycache__")
    )
    shutil.copytree(
        Path(kpbench.baselines.__file__).parent,
        folder / "kpbench" / "baselines",
        ignore=shutil.ignore_patterns("__pycache__", "policies", "results"),
    )
    return folder / "kpbench" / "tasks"


def test_a_third_domain_is_one_module(tmp_path):
    import kpbench.baselines
    import kpbench.tasks  # noqa: F401

    tasks = _copy_of_kpbench(tmp_path)
    (tasks / "hopper.py").write_text(HOPPER)
    environment = {**os.environ, "PYTHONPATH": str(tmp_path)}
    run = subprocess.run([sys.executable, "-c", CHECK], env=environment, capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0 and "hopper ok 12" in run.stdout, run.stderr[-3000:]


def test_the_shipped_domains_are_the_modules_that_declare_one():
    from kpbench.domain import Domain
    from kpbench.tasks import DOMAINS, cheetah, walker

    assert DOMAINS == {"cheetah": cheetah.DOMAIN, "walker": walker.DOMAIN}
    assert all(isinstance(domain, Domain) for domain in DOMAINS.values())
