import argparse
import json
import subprocess
import sys

import pytest

from kpbench import bench, cli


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
