import json
import shutil

import pytest

from kpbench.cli import main
from kpbench.errors import KpbenchError
from kpbench.rl.config import ConfigError
from kpbench.rl.runfolder import RunMismatchError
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
    planned = plan(["cheetah-joints"], [0, 1], tmp_path, TINY_STEPS, overrides=TINY)
    assert [r.seed for r in planned.todo] == [1] and [r.seed for r in planned.finished] == [0]
    # the run trained on: its checkpoint takes it on to a longer budget
    longer = plan(["cheetah-joints"], [0], tmp_path, 2 * TINY_STEPS, overrides=TINY)
    assert [r.seed for r in longer.todo] == [0] and not longer.finished and not longer.discard


def _finished_runs(tiny_run, out, *names):
    """The tiny run (cheetah-joints seed 1, 64 steps) as a sweep's finished run, with only ``names``."""
    run, _ = tiny_run
    folder = out / "cheetah-joints-v0" / "seed1"
    folder.mkdir(parents=True)
    for name in names:
        shutil.copyfile(run / name, folder / name)
    return folder


def test_a_longer_budget_than_a_finished_run_without_its_checkpoint_stops_the_sweep_before_any_work(
    tiny_run, tmp_path, capsys
):
    folder = _finished_runs(tiny_run, tmp_path, "result.json", "policy.onnx")  # as a Ray sweep leaves it
    lines = []
    with pytest.raises(RunMismatchError) as refused:
        sweep(["cheetah-joints"], [1], 1_000_000, tmp_path, overrides=TINY, log=lines.append)
    assert str(refused.value) == (
        f"{folder} holds cheetah-joints-v0 seed 1 finished at 64 steps and no checkpoint.pt to train on to the "
        "1,000,000 steps asked for; train into another --out, or pass --restart to discard it and start over"
    )
    assert not lines and sorted(p.name for p in folder.iterdir()) == ["policy.onnx", "result.json"]
    tiny_set = ["--set=env.num_envs=2", "--set=runner.num_steps_per_env=16", "--set=algorithm.num_mini_batches=2"]
    tiny_set += ["--set=algorithm.num_learning_epochs=2", "--set=evaluation.every_steps=32"]
    command = ["sweep", "--tasks", "cheetah-joints", "--seeds", "1", "--steps", "1000000", "--out", str(tmp_path)]
    assert main([*command, *tiny_set, "--set=evaluation.episodes=2"]) == 2
    assert capsys.readouterr().err.splitlines() == [f"kpbench sweep: error: {refused.value}"]
    with pytest.raises(RunMismatchError, match=r"finished at 64 steps, past the 32 steps asked for"):
        plan(["cheetah-joints"], [1], tmp_path, 32, overrides=TINY)
    with pytest.raises(RunMismatchError, match=r"\(algorithm\.gamma=0\.99\).*\(algorithm\.gamma=0\.9\)"):
        plan(
            ["cheetah-joints"], [1], tmp_path, 64, overrides={**TINY, "algorithm": {**TINY["algorithm"], "gamma": 0.9}}
        )
    assert plan(["cheetah-joints"], [1], tmp_path, 64, overrides=TINY).finished  # the same run: done


def test_restart_discards_the_folders_of_other_runs_and_trains_them_again(tiny_run, tmp_path):
    folder = _finished_runs(tiny_run, tmp_path, "result.json", "policy.onnx")
    (tmp_path / "cheetah-joints-v0" / "seed2").mkdir()
    planned = plan(["cheetah-joints"], [1, 2], tmp_path, 1_000_000, overrides=TINY, restart=True)
    assert [r.seed for r in planned.todo] == [1, 2] and [r.seed for r in planned.discard] == [1]
    lines = []
    trained = sweep(["cheetah-joints"], [1], TINY_STEPS, tmp_path, overrides=TINY, log=lines.append, restart=True)
    assert lines[0] == f"sweep: 1 run(s) to do, 0 already finished in {tmp_path}, 1 folder(s) of other runs discarded"
    assert len(trained) == 1 and json.loads((folder / "result.json").read_text())["env_steps"] == TINY_STEPS


def test_bad_config_values_and_workers_fail_before_any_folder_is_made(tmp_path):
    with pytest.raises(ConfigError, match=r"^env\.num_envs = 0: expected a whole number from 1 to 1,024"):
        sweep(["cheetah-joints"], [0], 32, tmp_path / "out", overrides={"env": {"num_envs": 0}})
    with pytest.raises(KpbenchError, match="--workers must be at least 1"):
        sweep(["cheetah-joints"], [0], 32, tmp_path / "out", workers=0)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_ray_sweep_on_a_real_local_instance_gathers_runs_into_the_same_layout(tmp_path):
    pytest.importorskip("ray", reason="Ray is the optional extra kpbench[ray]; scripts/setup.sh installs it")
    trained = sweep(["cheetah-joints"], [0, 1], TINY_STEPS, tmp_path, ray_address="local", overrides=TINY)
    assert len(trained) == 2
    for seed in (0, 1):
        folder = tmp_path / "cheetah-joints-v0" / f"seed{seed}"
        assert sorted(p.name for p in folder.iterdir()) == sorted(RETURNED_FILES)
        assert json.loads((folder / "result.json").read_text())["seed"] == seed
    assert sweep(["cheetah-joints"], [0, 1], TINY_STEPS, tmp_path, ray_address="local", overrides=TINY) == []
