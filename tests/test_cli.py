import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import kpbench
from kpbench import bench, cli, clitools, env_cli, loops
from kpbench.errors import KpbenchError

COMMANDS = clitools.command_paths(cli.build_parser())  # every (sub)command: none can miss its --help test


def kpbench_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "kpbench.cli", *args], capture_output=True, text=True, timeout=300)


def test_the_walk_finds_the_groups_and_their_commands():
    names = {" ".join(c) for c in COMMANDS}
    assert {
        "list",
        "bench env",
        "bench data",
        "bench detector",
        "bench train",
        "data verify",
        "baselines report",
    } <= names
    assert {"bench", "bench cli", "detector train", "score"} <= names
    assert not {"data bench", "detector bench", "train-bench"} & names  # never released: removed


# What --help, --version and list may not import: each of these takes a tenth of a second to
# seconds, and only the command that uses it should pay for it.
HEAVY = ("dm_control", "mujoco", "scipy", "torch", "onnxruntime", "onnx", "h5py", "matplotlib", "cv2")
HEAVY += ("safetensors", "tensordict", "rsl_rl", "ray", "minari", "tensorboard", "PIL")
# --version and --help import not even these (0.1 to 0.25 s of CPU each, with OpenBLAS's threads):
# `import kpbench` registers the ids with Gymnasium when Gymnasium is imported (gym_registration).
FOR_HELP = (*HEAVY, "numpy", "gymnasium")

_IMPORTED_BY = """
import importlib.util, json, sys
from kpbench import cli
argvs, heavy = json.loads(sys.argv[1])
for argv in argvs:
    try:
        cli.main(argv)
    except SystemExit:
        pass
# A module that kpbench.lazy made is in sys.modules from the start, but loaded only once used.
loaded = [m for m, module in sys.modules.items() if type(module) is not importlib.util._LazyModule]
print(json.dumps(sorted(m for m in loaded if m.split(".")[0] in heavy)))
"""


def _heavy_imports(*argvs: list[str], env: dict | None = None, heavy: tuple[str, ...] = HEAVY) -> list[str]:
    """The ``heavy`` modules that running ``argvs`` one after the other imports in a fresh interpreter."""
    command = [sys.executable, "-c", _IMPORTED_BY, json.dumps([argvs, heavy])]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, env=env, check=True)
    return json.loads(result.stdout.splitlines()[-1])


def test_help_and_version_import_neither_numpy_nor_gymnasium():
    assert _heavy_imports(["--version"], ["--help"], *([*c, "--help"] for c in COMMANDS), heavy=FOR_HELP) == []


def test_importing_kpbench_registers_the_ids_with_gymnasium_whenever_it_is_imported():
    script = """
import sys, kpbench{first}
assert ("gymnasium" in sys.modules) == {imported}, "import kpbench alone imports no Gymnasium"
{then}
import gymnasium
assert "kpbench/walker-joints-v0" in gymnasium.registry
gymnasium.make("kpbench/cheetah-joints-v0").reset(seed=0)
"""
    cases = [  # Gymnasium first; kpbench first; first imported by kpbench's observations or registry
        ("; import gymnasium", True, ""),
        ("", False, ""),
        ("", False, "import kpbench.observations"),
        ("", False, "import kpbench.detector.config, kpbench.registry"),
    ]
    for first, imported, then in cases:
        code = script.format(first=first, imported=imported, then=then)
        subprocess.run([sys.executable, "-c", code], check=True, timeout=300)


def test_lazy_choices_are_named_only_when_a_value_is_checked():
    calls = []
    choices = clitools.LazyChoices(lambda: calls.append(1) or ["walker", "cheetah"])
    parser = clitools.argparse.ArgumentParser()
    parser.add_argument("--domains", nargs="+", metavar="DOMAIN", choices=choices)
    assert "DOMAIN" in parser.format_help() and not calls
    assert parser.parse_args(["--domains", "walker"]).domains == ["walker"] and calls == [1]
    with pytest.raises(SystemExit):
        parser.parse_args(["--domains", "hopper"])
    assert calls == [1]  # named once


def test_list_and_info_build_no_env_once_the_model_sizes_are_cached(tmp_path):
    env = {**os.environ, "KPBENCH_HOME": str(tmp_path)}
    assert "mujoco" in _heavy_imports(["list"], env=env)  # the first list compiles the models, once
    assert (tmp_path / "model-sizes.json").exists()
    assert _heavy_imports(["list"], ["info", "walker-learned-kp"], ["info", "cheetah-pixels-textured"], env=env) == []


def test_info_states_the_spaces_the_env_has(capsys):
    assert cli.main(["info", "cheetah-true-kp"]) == 0
    info = json.loads(capsys.readouterr().out)
    env = kpbench.make("cheetah-true-kp")
    try:
        assert info["observation_space"] == str(env.observation_space)
        assert info["action_space"] == str(env.action_space)
        assert info["keypoints"] == list(env.robot.keypoint_names)
        assert info["joint_positions"] == list(env.robot.joint_names)
    finally:
        env.close()


def test_a_stale_or_corrupt_model_sizes_cache_is_recompiled(tmp_path, monkeypatch):
    from kpbench import robot

    monkeypatch.setenv("KPBENCH_HOME", str(tmp_path))
    (tmp_path / "model-sizes.json").write_text("{not json")
    robot._model_dims.cache_clear()
    try:
        assert robot._model_dims("walker") == (9, 6)
        cached = json.loads((tmp_path / "model-sizes.json").read_text())
        assert list(cached.values()) == [[9, 6]]  # the key names the module's source and the versions
        (key,) = cached
        (tmp_path / "model-sizes.json").write_text(json.dumps({key: "garbage"}))
        robot._model_dims.cache_clear()
        assert robot._model_dims("walker") == (9, 6)
    finally:
        robot._model_dims.cache_clear()


@pytest.mark.parametrize(
    "argv", [["train-bench"], ["data", "bench"], ["detector", "bench"], ["bench", "--seconds", "0.1"]]
)
def test_the_never_released_spellings_are_gone(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(argv)
    assert exit_info.value.code == 2 and "deprecated" not in capsys.readouterr().err


def test_bench_cli_measures_a_child_and_tabulates_against_the_targets(tmp_path):
    cpu, wall = bench.child_seconds(["-c", "sum(range(10**6))"])
    assert 0 < cpu and 0 < wall
    with pytest.raises(RuntimeError, match="exited 3"):
        bench.child_seconds(["-c", "raise SystemExit(3)"])
    rows = [bench.CliRow("python -c pass", None, 0.02, 0.03, 0.05), bench.CliRow("kpbench list", 1.0, 1.5, 1.6, 2.0)]
    table = bench.cli_table(rows)
    assert "OVER" in table.splitlines()[-1] and "ok" not in table
    bench.write_cli_json(rows, str(tmp_path / "cli.json"), repeats=3, steal=0.0)
    report = json.loads((tmp_path / "cli.json").read_text())
    assert report["repeats"] == 3 and report["rows"][1]["cpu_s"] == 1.5


def test_bench_cli_times_every_command_s_help():
    labels = [label for label, _, _ in bench.cli_lines()]
    assert {f"kpbench {' '.join(c)} --help" for c in COMMANDS} <= set(labels)
    assert {"kpbench --version", "kpbench list", "kpbench info walker-learned-kp", "python -c pass"} <= set(labels)


@pytest.mark.parametrize("command", [[], *COMMANDS], ids=lambda c: " ".join(c) or "kpbench")
def test_help_on_every_command(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main([*command, "--help"])
    assert exit_info.value.code == 0
    assert "usage: kpbench" in capsys.readouterr().out


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--version"])
    assert exit_info.value.code == 0 and capsys.readouterr().out.startswith("kpbench ")


@pytest.mark.parametrize(
    "args, message",
    [
        (["info", "walker-jionts"], "did you mean 'walker-joints'"),
        (["render", "walker-joints", "--out", "x.gif"], "must end in .png"),
        (["render", "walker-joints", "--out", "x.png", "--steps", "-1"], "--steps must be >= 0"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, message):
    result = kpbench_cli(*args)
    assert result.returncode == 2
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_a_kpbench_error_is_one_stderr_line_and_exit_2(monkeypatch, capsys):
    def refuse(args):
        raise KpbenchError("no such thing")

    monkeypatch.setattr(env_cli, "_info", refuse)
    assert cli.main(["info", "walker-joints"]) == 2
    captured = capsys.readouterr()
    assert captured.err == "kpbench info: error: no such thing\n" and captured.out == ""


@pytest.mark.parametrize("error", [ZeroDivisionError, ValueError, OSError, KeyError])
def test_any_other_exception_is_a_bug_and_propagates(monkeypatch, error):
    def fail(args):
        raise error("a bug")

    monkeypatch.setattr(env_cli, "_info", fail)
    with pytest.raises(error, match="a bug"):
        cli.main(["info", "walker-joints"])


@pytest.mark.parametrize(
    "args, message",
    [
        (["data", "verify", "{missing}/data.h5"], "no such dataset file"),
        (["data", "list", "--catalogue", "{missing}/catalogue.json"], "unreadable catalogue"),
        (["detector", "eval", "{missing}/detector", "--dataset", "{missing}/data.h5"], "no such detector"),
        (["detector", "video", "{missing}/detector", "--task", "walker-pixels", "--out", "{tmp}/v.mp4"], "no such"),
        (["evaluate", "cheetah-joints", "--policy", "{missing}/policy.onnx"], "no such policy file"),
        (["baselines", "collect", "{missing}/runs", "--baselines", "{tmp}/b"], "no such folder"),
        (["baselines", "report", "--results", "{missing}/results", "--out", "{tmp}/b"], "no result files"),
        (["reference-submission", "--results", "{missing}/results", "--out", "{tmp}/s.json"], "no such folder"),
    ],
)
def test_a_missing_file_named_on_the_command_line_is_one_line(args, message, tmp_path, capsys):
    paths = {"missing": str(tmp_path / "missing"), "tmp": str(tmp_path)}
    assert cli.main([a.format(**paths) for a in args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and err.startswith(f"kpbench {args[0]}: error: ")


def _corrupt_detector(folder: Path, card_follows: bool) -> Path:
    """A detector whose weights file has a flipped byte in its header; ``card_follows``: its card
    records the corrupt file's sha256, so that only safetensors itself can tell."""
    from kpbench.observations import weights
    from kpbench.observations.network import DetectorConfig, KeypointDetector

    weights.save(KeypointDetector(DetectorConfig(keypoints=4)), folder)
    path = folder / weights.WEIGHTS
    data = bytearray(path.read_bytes())
    data[10] ^= 0xFF
    path.write_bytes(bytes(data))
    if card_follows:
        card = json.loads((folder / weights.CONFIG).read_text())
        (folder / weights.CONFIG).write_text(json.dumps({**card, "sha256": weights.weights_sha256(folder)}))
    return folder


@pytest.mark.parametrize("card_follows, message", [(False, "that its detector.json records"), (True, "not a readable")])
@pytest.mark.parametrize("command", ["eval", "video"])
def test_detector_commands_give_one_line_for_corrupt_weights(command, card_follows, message, tmp_path, capsys):
    folder = str(_corrupt_detector(tmp_path / "detector", card_follows))
    options = {
        "eval": ["--dataset", str(tmp_path / "data.h5")],
        "video": ["--task", "walker-pixels", "--steps", "1", "--out", str(tmp_path / "v.mp4")],
    }
    assert cli.main(["detector", command, folder, *options[command]]) == 2
    err = capsys.readouterr().err
    assert err.startswith("kpbench detector: error: ") and message in err and len(err.strip().splitlines()) == 1


def _fake_env_bench(monkeypatch):
    rows = [bench.Row("cheetah", bench.RAW, "single", 1000.0, 1.0, 2.0)]
    monkeypatch.setattr(bench, "run", lambda *args, **kwargs: rows)
    return rows


def test_bench_env_prints_no_notice(monkeypatch, capsys):
    _fake_env_bench(monkeypatch)
    assert cli.main(["bench", "env", "--seconds", "0.1"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and "dm_control" in captured.out


def test_bench_with_a_killed_worker_exits_2_naming_the_worker(monkeypatch, capsys):
    made = []

    def killed_async_loop(task_id, num_envs=2):
        envs, loop = loops.async_loop(task_id, num_envs)
        made.append(envs)
        os.kill(envs.worker_pids[0], signal.SIGKILL)
        return envs, loop

    monkeypatch.setattr(bench, "raw_dm_control", lambda *args, **kwargs: 1000.0)
    monkeypatch.setattr(bench, "async_loop", killed_async_loop)
    args = ["bench", "env", "--domains", "cheetah", "--observations", "joints", "--backgrounds", "black"]
    try:
        assert cli.main([*args, "--seconds", "0.1"]) == 2
    finally:
        for envs in made:
            envs.close()
    captured = capsys.readouterr()
    last = captured.err.strip().splitlines()[-1]  # after the progress bar
    assert last.startswith("kpbench bench: error: cheetah-joints-v0 worker 1 (pid ") and "SIGKILL" in last
    assert "Traceback" not in captured.err and "dm_control" not in captured.out


def test_a_broken_pipe_that_is_not_stdout_is_a_bug(monkeypatch):
    def fail(args):
        raise BrokenPipeError(32, "Broken pipe")  # as a subprocess's stdin, say, would

    monkeypatch.setattr(env_cli, "_info", fail)
    with pytest.raises(BrokenPipeError):
        cli.main(["info", "walker-joints"])


@pytest.mark.parametrize("unbuffered", ["1", ""])
def test_a_closed_stdout_ends_quietly_with_0(unbuffered):
    reader, writer = os.pipe()
    os.close(reader)  # `kpbench list | head` once head has gone
    environment = {**os.environ, "PYTHONUNBUFFERED": unbuffered}
    try:
        command = [sys.executable, "-m", "kpbench.cli", "list"]
        result = subprocess.run(command, stdout=writer, stderr=subprocess.PIPE, text=True, env=environment)
    finally:
        os.close(writer)
    assert (result.returncode, result.stderr) == (0, "")


def _children(pid: int) -> list[int]:
    children = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(child) for child in children.read_text().split()] if children.exists() else []


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="finds the workers in /proc")
def test_the_bench_command_exits_2_when_a_worker_is_killed():
    command = [sys.executable, "-m", "kpbench.cli", "bench", "env", "--domains", "cheetah"]
    options = ["--observations", "joints", "--backgrounds", "black", "--seconds", "1", "--json", os.devnull]
    process = subprocess.Popen([*command, *options], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        workers, deadline = [], time.monotonic() + 120
        while not workers and process.poll() is None and time.monotonic() < deadline:
            # The workers are the forkserver's children, the grandchildren of the command.
            for child in _children(process.pid):
                with contextlib.suppress(OSError):
                    if b"forkserver" in Path(f"/proc/{child}/cmdline").read_bytes():
                        workers = _children(child)
            time.sleep(0.02)
        assert workers, "no worker appeared"
        os.kill(workers[0], signal.SIGKILL)
        out, err = process.communicate(timeout=120)
    finally:
        process.kill()
    assert process.returncode == 2 and "dm_control" not in out
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"kpbench bench: error: cheetah-joints-v0 worker 1 (pid {workers[0]}) was killed by SIGKILL")
