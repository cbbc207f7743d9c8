"""The ``kpbench`` command: the commands of each package (their ``add_commands``), assembled.

Only kpbench's own errors (``kpbench.errors.KpbenchError``: a bad argument, a missing file, a
refused input, a vector env's dead worker) end a command with a one-line message and exit status 2;
any other exception is a bug and propagates with its traceback. A closed stdout (output piped into
``head``) ends it quietly with status 0."""

from __future__ import annotations

import argparse
import os
import select
import sys

import kpbench
from kpbench.errors import KpbenchError

BENCH_DESCRIPTION = (
    "Speed benchmarks, each printing a table (--json FILE: also as JSON): env (steps/s against raw "
    "dm_control), data (dataset collection and reading), detector (inference, training, learned-kp envs), "
    "train (PPO training throughput), cli (CPU time of the commands that answer at once)."
)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every ``kpbench`` command; each sets ``run``, the function that runs it."""
    # Imported here, so that importing this module stays cheap. The command modules import only what
    # declaring their options needs (tests/test_cli.py checks --help imports nothing heavy).
    from kpbench import env_cli
    from kpbench.datasets import cli as datasets_cli
    from kpbench.detector import cli as detector_cli
    from kpbench.rl import cli as rl_cli
    from kpbench.scoring import cli as scoring_cli

    parser = argparse.ArgumentParser(
        prog="kpbench",
        description="kpbench: joints vs. true keypoints vs. learned keypoints on dm_control's cheetah and walker.",
    )
    parser.add_argument("--version", action="version", version=f"kpbench {kpbench.__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    env_cli.add_commands(commands)
    bench = commands.add_parser(
        "bench", help="speed benchmarks: env, data, detector, train, cli", description=BENCH_DESCRIPTION
    )
    benchmarks = bench.add_subparsers(dest="benchmark", required=True, metavar="BENCHMARK")
    for package in (env_cli, datasets_cli, detector_cli, rl_cli):
        package.BENCHMARK.add_to(benchmarks)
    env_cli.CLI_BENCHMARK.add_to(benchmarks)
    for package in (datasets_cli, detector_cli, rl_cli, scoring_cli):
        package.add_commands(commands)
    return parser


def _stdout_closed() -> bool:
    """Whether the reader of stdout has gone (``kpbench list | head``), rather than some other pipe
    having broken."""
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        return True
    try:
        descriptor = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # not a file: captured or replaced
        return False
    if not hasattr(select, "poll"):
        return False
    poller = select.poll()
    poller.register(descriptor, select.POLLOUT)
    return any(events & select.POLLERR for _, events in poller.poll(0))  # a pipe without a reader


def main(argv: list[str] | None = None) -> int:
    """Runs the command ``argv`` (default: the process's arguments); returns its exit status."""
    try:
        args = build_parser().parse_args(argv)  # seconds: it imports torch
    except KeyboardInterrupt:  # Ctrl-C before the command began: one line, the shell's status for it
        print("kpbench: interrupted while starting; nothing was done", file=sys.stderr)
        return 130
    try:
        args.run(args)
        sys.stdout.flush()  # here, not at exit: a reader that is gone is then seen below
    except BrokenPipeError:
        if not _stdout_closed():
            raise
        # Python flushes stdout again at exit, which would report the same broken pipe.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KpbenchError as error:
        print(f"kpbench {args.command}: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
