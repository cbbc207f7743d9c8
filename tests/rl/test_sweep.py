import json

import pytest

from kpbench.errors import KpbenchError
from kpbench.rl.sweep import RETURNED_FILES, parse_seeds, plan, sweep

from .conftest import TINY

TINY_STEPS = 32  # one update


def test_seed_ranges_and_lists():
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("0,3,7") == [0, 3, 7] and parse_seeds("0-2,9") == [0, 1, 2, 9]
    with pytest.raises(KpbenchError, match="expected a range like 0-4"):
        parse_seeds("zero")


def test_process_pool_sweep_resumes_skipping_finished_runs(tmp_path):
    lines = []
    # async envs: a pool worker must be allowed to start env workers (learned-kp runs need them)
    overrides = {**TINY, "env": {"num_envs": 2, "vectorization": "async"}}
    trained = sweep(["cheetah-joints"], [0], TINY_STEPS, tmp_path, overrides=overrides, log=lines.append)
    assert [(run.task, run.seed) for run in trained] == [("cheetah-joints-v0", 0)]
    folder = tmp_path / "cheetah-joints-v0" / "seed0"
    assert json.loads((folder / "result.json").read_text())["env_steps"] == TINY_STEPS
    again = sweep(["cheetah-joints"], [0], TINY_STEPS, tmp_path, overrides=TINY, log=lines.append)
    assert again == [] and lines[-1].startswith("sweep: 0 run(s) to do, 1 already finished")
    todo, finished = plan(["cheetah-joints"], [0, 1], tmp_path)
    assert [r.seed for r in todo] == [1] and [r.seed for r in finished] == [0]


def test_ray_sweep_on_a_real_local_instance_gathers_runs_into_the_same_layout(tmp_path):
    pytest.importorskip("ray", reason="Ray is the optional extra kpbench[ray]; scripts/setup.sh installs it")
    trained = sweep(["cheetah-joints"], [0, 1], TINY_STEPS, tmp_path, ray_address="local", overrides=TINY)
    assert len(trained) == 2
    for seed in (0, 1):
        folder = tmp_path / "cheetah-joints-v0" / f"seed{seed}"
        assert sorted(p.name for p in folder.iterdir()) == sorted(RETURNED_FILES)
        assert json.loads((folder / "result.json").read_text())["seed"] == seed
    assert sweep(["cheetah-joints"], [0, 1], TINY_STEPS, tmp_path, ray_address="local", overrides=TINY) == []
