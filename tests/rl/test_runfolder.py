"""Run folders never mix: ``kpbench train`` resumes, extends or skips a folder only when it holds the
run asked for (task, seed, config, budget), says so, and ends on Ctrl-C with one line."""

import json
import shlex
import shutil

import pytest
import torch

from kpbench.cli import main
from kpbench.errors import KpbenchError
from kpbench.fileio import load_torch_state
from kpbench.rl import train as training
from kpbench.rl.runfolder import RunMismatchError
from kpbench.rl.train import train

from .conftest import TINY

# TINY as --set options of the command line
TINY_SET = [
    "--set=env.num_envs=2",
    "--set=runner.num_steps_per_env=16",
    "--set=algorithm.num_mini_batches=2",
    "--set=algorithm.num_learning_epochs=2",
    "--set=evaluation.every_steps=32",
    "--set=evaluation.episodes=2",
]


def _copy(run, folder, *names):
    """The tiny run's folder (``names``: only those files) at ``folder``."""
    if names:
        folder.mkdir(parents=True)
        for name in names:
            shutil.copyfile(run / name, folder / name)
    else:
        shutil.copytree(run, folder, ignore=shutil.ignore_patterns("rsl_rl"))
    return folder


def test_a_checkpoint_of_another_task_and_seed_is_refused_in_one_line_naming_both(tiny_run, tmp_path, capsys):
    out, _ = tiny_run  # cheetah-joints seed 1
    folder = _copy(out, tmp_path / "D", "checkpoint.pt")
    before = (folder / "checkpoint.pt").read_bytes()
    command = ["train", "walker-joints", "--seed", "9", "--steps", "32", "--out", str(folder), *TINY_SET]
    assert main(command) == 2
    [line] = capsys.readouterr().err.splitlines()
    assert "holds cheetah-joints-v0 seed 1, at step 64 (checkpoint.pt)" in line
    assert "not the run asked for: walker-joints-v0 seed 9" in line and "--restart" in line
    assert (folder / "checkpoint.pt").read_bytes() == before and sorted(p.name for p in folder.iterdir()) == [
        "checkpoint.pt"
    ]


def test_another_seed_into_a_finished_folder_is_refused(tiny_run, tmp_path):
    out, result = tiny_run
    folder = _copy(out, tmp_path / "D")
    with pytest.raises(
        RunMismatchError, match=r"holds cheetah-joints-v0 seed 1, finished at 64 steps \(result\.json\), not"
    ):
        train("cheetah-joints", 64, 5, folder, overrides=TINY, progress=False)
    assert json.loads((folder / "result.json").read_text()) == json.loads(json.dumps(result))


def test_another_config_is_another_run_and_names_the_values_that_differ(tiny_run, tmp_path):
    out, _ = tiny_run
    folder = _copy(out, tmp_path / "D", "checkpoint.pt")
    other = {**TINY, "algorithm": {**TINY["algorithm"], "learning_rate": 1e-4}}
    with pytest.raises(RunMismatchError, match=r"seed 1 \(algorithm\.learning_rate=0\.0003\).*seed 1 \(algorithm\.le"):
        train("cheetah-joints", 64, 1, folder, overrides=other, progress=False)


def test_restart_discards_the_other_run_and_a_rounded_budget_is_said(tiny_run, tmp_path):
    out, _ = tiny_run
    folder = _copy(out, tmp_path / "D")
    (folder / "policy-300k.onnx").write_bytes(b"the cheetah's")
    lines = []
    result = train("walker-joints", 20, 9, folder, overrides=TINY, progress=False, restart=True, log=lines.append)
    assert result["task"]["id"] == "walker-joints-v0" and result["seed"] == 9 and result["steps"] == 20
    assert [e["env_steps"] for e in result["evaluations"]] == [32] and result["timing"]["parts"] == 1
    assert not (folder / "policy-300k.onnx").exists()
    assert lines[0] == (
        "--steps 20 rounded up to 32: whole PPO updates of 32 env steps (env.num_envs 2 x runner.num_steps_per_env 16)"
    )
    assert lines[1].startswith("--restart: discarded the run") and not any("resuming" in line for line in lines)
    recorded = json.loads(load_torch_state(folder / "checkpoint.pt", KpbenchError)["run_json"])
    assert (recorded["seed"], recorded["steps"], recorded["config"]["task"]) == (9, 20, "walker-joints-v0")


def test_a_whole_number_of_updates_is_not_announced(tiny_run):
    _, result = tiny_run
    assert result["steps"] == result["env_steps"] == 64


def test_a_finished_run_asked_for_again_is_not_trained_again(tiny_run, tmp_path):
    out, result = tiny_run
    folder = _copy(out, tmp_path / "D")
    lines = []
    assert train("cheetah-joints", 64, 1, folder, overrides=TINY, progress=False, log=lines.append) == json.loads(
        json.dumps(result)
    )
    assert lines == [f"{folder} already holds this run, finished (64 steps): nothing to do (--restart trains it again)"]
    # threads and the way envs are stepped change how a run is computed, not which run it is
    other = {**TINY, "threads": {"update": 2}, "env": {"num_envs": 2, "vectorization": "async"}}
    assert train("cheetah-joints", 50, 1, folder, overrides=other, progress=False, log=lines.append)["seed"] == 1


def test_a_finished_run_is_extended_to_a_longer_budget_saying_from_which_step(tiny_run, tmp_path, monkeypatch):
    monkeypatch.setattr(training, "KEPT_POLICIES", {64: "policy-64.onnx"})
    out, _ = tiny_run
    folder = _copy(out, tmp_path / "D")
    lines = []
    result = train("cheetah-joints", 96, 1, folder, overrides=TINY, progress=False, log=lines.append)
    assert lines == [
        f"extending the finished 64-step run in {folder} to 96 steps",
        f"resuming {folder / 'checkpoint.pt'} at step 64 of 96",
    ]
    assert [e["env_steps"] for e in result["evaluations"]] == [32, 64, 96] and result["timing"]["parts"] == 2
    # its final policy at 64 steps stays, as the policy at that budget, as a run passing it keeps it
    assert (folder / "policy-64.onnx").read_bytes() == (out / "policy.onnx").read_bytes()
    assert [at["env_steps"] for at in result["policies_at"]] == [64]


def test_budgets_a_folder_cannot_reach_are_refused(tiny_run, tmp_path):
    out, _ = tiny_run
    folder = _copy(out, tmp_path / "D")
    with pytest.raises(
        RunMismatchError, match=r"finished at 64 steps, past the 32 steps asked for; ask for --steps 64"
    ):
        train("cheetah-joints", 32, 1, folder, overrides=TINY, progress=False)
    (folder / "checkpoint.pt").unlink()
    with pytest.raises(RunMismatchError, match=r"64 steps and no checkpoint\.pt to train on to the 96 steps asked for"):
        train("cheetah-joints", 96, 1, folder, overrides=TINY, progress=False)


def test_a_checkpoint_from_before_runs_were_recorded_is_read_with_its_config_json(tiny_run, tmp_path):
    out, result = tiny_run
    folder = _copy(out, tmp_path / "D", "checkpoint.pt", "config.json")
    state = load_torch_state(folder / "checkpoint.pt", KpbenchError)
    del state["run_json"]
    torch.save(state, folder / "checkpoint.pt")
    with pytest.raises(RunMismatchError, match=r"holds cheetah-joints-v0 seed 1, at step 64 \(config\.json\)"):
        train("cheetah-joints", 64, 2, folder, overrides=TINY, progress=False)
    assert train("cheetah-joints", 64, 1, folder, overrides=TINY, progress=False)["final"] == result["final"]
    (folder / "config.json").unlink()
    (folder / "result.json").unlink()
    with pytest.raises(RunMismatchError, match=r"checkpoint\.pt does not say which run it is"):
        train("cheetah-joints", 64, 1, folder, overrides=TINY, progress=False)


def _interrupt_at_evaluation(monkeypatch, number):
    """Ctrl-C as the ``number``-th evaluation starts (the first comes after the first update,
    before its checkpoint is written)."""
    calls = []
    real = training.run_episodes

    def run_episodes(*args, **kwargs):
        calls.append(1)
        if len(calls) == number:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(training, "run_episodes", run_episodes)


def test_ctrl_c_ends_with_one_line_saying_what_was_kept_and_the_command_that_resumes(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "D"
    command = ["train", "cheetah-joints", "--steps", "64", "--seed", "2", "--out", str(folder), "--restart", *TINY_SET]
    _interrupt_at_evaluation(monkeypatch, 2)
    with pytest.raises(SystemExit) as stopped:
        main(command)
    assert stopped.value.code == 130
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]
    assert "Traceback" not in err and last.startswith(
        f"kpbench train: interrupted; kept {folder / 'checkpoint.pt'} at step 32 of 64; resume with: kpbench train "
    )
    resume = shlex.split(last.split("resume with: ", 1)[1])
    assert resume[:2] == ["kpbench", "train"] and "--restart" not in resume
    monkeypatch.undo()
    assert main(resume[1:]) == 0
    assert f"resuming {folder / 'checkpoint.pt'} at step 32 of 64" in capsys.readouterr().err
    result = json.loads((folder / "result.json").read_text())
    assert [e["env_steps"] for e in result["evaluations"]] == [32, 64] and result["timing"]["parts"] == 2


def test_ctrl_c_before_the_first_checkpoint_says_nothing_was_kept(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "D"
    _interrupt_at_evaluation(monkeypatch, 1)
    with pytest.raises(SystemExit) as stopped:
        main(["train", "cheetah-joints", "--steps", "32", "--out", str(folder), *TINY_SET])
    assert stopped.value.code == 130
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("kpbench train: interrupted; nothing kept (no update had finished); start again with: ")
    _interrupt_at_evaluation(monkeypatch, 1)
    with pytest.raises(training.Interrupted) as interrupted:  # the API's exception is a KeyboardInterrupt
        train("cheetah-joints", 32, 0, folder, overrides=TINY, progress=False)
    assert isinstance(interrupted.value, KeyboardInterrupt) and interrupted.value.kept_steps is None


def test_ctrl_c_before_training_begins_leaves_the_folder_and_says_so(tmp_path, capsys, monkeypatch):
    from kpbench.rl import config

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(config, "prepare", interrupted)
    with pytest.raises(SystemExit) as stopped:
        main(["train", "cheetah-joints", "--out", str(tmp_path / "D"), "--restart"])
    assert stopped.value.code == 130
    assert capsys.readouterr().err.splitlines() == [
        f"kpbench train: interrupted; {tmp_path / 'D'} left as it was; run again with: kpbench train cheetah-joints "
        f"--steps 1000000 --seed 0 --out {shlex.quote(str(tmp_path / 'D'))} --restart"
    ]
