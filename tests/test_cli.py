import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from kpbench import bench, cli, env_cli, loops
from kpbench.errors import KpbenchError


def _commands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    """Every (sub)command the parser has, so that a new one cannot miss its --help test."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield [*prefix, name]
                yield from _commands(sub, (*prefix, name))


COMMANDS = list(_commands(cli.build_parser()))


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
    assert {"bench", "data bench", "detector bench", "train-bench", "detector train", "score"} <= names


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


def test_bench_without_a_benchmark_is_the_env_benchmark_with_a_deprecation_notice(monkeypatch, tmp_path, capsys):
    _fake_env_bench(monkeypatch)
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--seconds", "0.1", "--domains", "cheetah", "--json", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.err == "kpbench: `kpbench bench [OPTIONS]` is deprecated and goes in the next version; " + (
        "use `kpbench bench env [OPTIONS]`\n"
    )
    assert "dm_control" in captured.out and "CPU time stolen" in captured.out and f"wrote {out}" in captured.out
    assert json.loads(out.read_text())["seconds_per_config"] == 0.1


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
