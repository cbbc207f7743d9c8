"""The PPO commands of ``kpbench``: ``train``, ``evaluate``, ``sweep``, ``baselines`` and ``bench train``."""

from __future__ import annotations

import argparse
import shlex
import sys

from kpbench import clitools
from kpbench.errors import InvalidArgumentError

INTERRUPTED = 130  # the exit status of a command ended by Ctrl-C (128 + SIGINT), as shells report it
RESTART_HELP = "discard what OUT holds (its checkpoint, result, policies and logs) and train from scratch"


def parse_overrides(items: list[str]) -> dict:
    """``["algorithm.learning_rate=1e-4", "env.num_envs=4"]`` -> a nested dict; values are TOML
    (numbers, booleans, "strings", [lists])."""
    from kpbench.rl.config import tomllib

    overrides: dict = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or "." not in key:
            raise InvalidArgumentError(f"--set {item!r}: expected SECTION.KEY=VALUE, e.g. algorithm.learning_rate=1e-4")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text  # a bare word: a string
        *sections, last = key.split(".")
        node = overrides
        for section in sections:
            node = node.setdefault(section, {})
        node[last] = value
    return overrides


def _train(args: argparse.Namespace) -> None:
    try:
        from kpbench.rl.train import train  # seconds: torch

        result = train(
            args.task_id, args.steps, args.seed, args.out, args.config, parse_overrides(args.set), restart=args.restart
        )
    except KeyboardInterrupt as stop:
        # one line, not a traceback: what is kept, and the command that goes on from it
        if not hasattr(stop, "kept"):  # not train's Interrupted: before training began (importing torch, say)
            kept, again, command = f"{args.out} left as it was", "run again with", _train_command(args, args.restart)
        else:  # --restart has done its work by now: going on from the checkpoint must not discard it
            again = "start again with" if stop.kept_steps is None else "resume with"
            kept, command = stop.kept(), _train_command(args, restart=False)
        print(f"kpbench train: interrupted; {kept}; {again}: {command}", file=sys.stderr)
        raise SystemExit(INTERRUPTED) from None
    final, timing = result["final"], result["timing"]
    print(
        f"{result['task']['id']} seed {args.seed}: {result['env_steps']:,} env steps in {timing['seconds']:.0f} s "
        f"({timing['env_steps_per_second']} steps/s); evaluation return {final['mean']:.1f} +- {final['std']:.1f}"
    )
    print(f"run folder {args.out}: result.json, policy.onnx, returns.csv; TensorBoard: tensorboard --logdir {args.out}")


def _train_command(args: argparse.Namespace, restart: bool) -> str:
    """The ``kpbench train`` command line of ``args``, with --restart or without."""
    words = ["kpbench", "train", args.task_id, "--steps", str(args.steps), "--seed", str(args.seed), "--out", args.out]
    words += ["--config", args.config] if args.config else []
    words += ["--restart"] if restart else []
    for item in args.set:
        words += ["--set", item]
    return shlex.join(words)


def _evaluate(args: argparse.Namespace) -> None:
    from kpbench.evaluation import evaluate_onnx
    from kpbench.fileio import write_json_atomic

    options = {"include_confidence": True} if args.include_confidence else {}
    report = evaluate_onnx(args.task_id, args.policy, args.episodes, args.seed, args.vectorization, **options)
    print(f"{report['task']['id']}: return {report['mean']:.1f} +- {report['std']:.1f} over {args.episodes} episodes")
    if args.json:
        write_json_atomic(args.json, report)
        print(f"wrote {args.json}")


def _sweep(args: argparse.Namespace) -> None:
    from kpbench.rl.sweep import parse_seeds, sweep

    tasks = [task for text in args.tasks for task in text.split(",") if task]
    sweep(
        tasks,
        parse_seeds(args.seeds),
        args.steps,
        args.out,
        workers=args.workers,
        ray_address=args.ray,
        config_file=args.config,
        overrides=parse_overrides(args.set),
        restart=args.restart,
    )


def _train_bench(args: argparse.Namespace) -> None:
    from kpbench.rl import bench

    rows = bench.run(args.tasks, args.iterations, args.threads, args.load)
    clitools.print_table(bench.table(rows), args.json, lambda path: bench.write_json(rows, path, args.iterations))


def _baselines_collect(args: argparse.Namespace) -> None:
    from kpbench.rl.report import collect

    copied = collect(args.runs, args.baselines)
    print(f"copied {len(copied)} finished run(s) into {args.baselines}/results and {args.baselines}/policies")


def _baselines_report(args: argparse.Namespace) -> None:
    from kpbench.rl.report import report

    print(report(args.results, args.out))
    print(f"wrote {args.out}/learning_curves.png and {args.out}/RESULTS.md")


def _add_config_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", help="a PPO config file (default: baselines/<domain>-<observation>.toml)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config value, e.g. --set algorithm.learning_rate=1e-4 (repeatable)",
    )


def add_commands(commands: argparse._SubParsersAction) -> None:
    """Adds ``train``, ``evaluate``, ``sweep`` and the ``baselines`` group to the ``kpbench`` command."""
    p = commands.add_parser(
        "train",
        help="train PPO (rsl-rl) on a task",
        description="Train the reference PPO (rsl-rl, the study's Table 1) on a task. A run is its task, seed, "
        "config and budget; OUT/checkpoint.pt and OUT/result.json record it. If OUT holds this run, it resumes "
        "from the checkpoint (or, finished at fewer steps, trains on; finished, does nothing); if OUT holds "
        "another run, it refuses (--restart discards it). Ctrl-C stops it, saying what was kept and the "
        "command that resumes (exit status 130).",
    )
    p.add_argument("task_id", metavar="TASK_ID")
    p.add_argument(
        "--steps",
        type=int,
        default=1_000_000,
        help="env steps (default 1,000,000), rounded up to whole PPO updates (4,000 steps in the baseline configs)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--restart", action="store_true", help=RESTART_HELP)
    _add_config_options(p)
    p.set_defaults(run=_train)

    p = commands.add_parser(
        "evaluate",
        help="evaluate an ONNX policy",
        description="Run an ONNX policy (onnxruntime, deterministic) for N episodes seeded SEED, SEED+1, ...",
    )
    p.add_argument("task_id", metavar="TASK_ID")
    p.add_argument("--policy", required=True, help="an .onnx policy (kpbench train writes policy.onnx)")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (default 0)")
    p.add_argument("--vectorization", default="sync", choices=["sync", "async"])
    p.add_argument(
        "--include-confidence",
        action="store_true",
        help="learned-kp tasks: append the detector's keypoint confidences to the observation, as a policy "
        "trained with baselines/learned-kp-confidence.toml expects",
    )
    p.add_argument("--json", help="write the report here")
    p.set_defaults(run=_evaluate)

    p = commands.add_parser(
        "sweep",
        help="many training runs, locally or on Ray",
        description="Train every (task, seed) into OUT/<task>/seed<S>/: finished runs of the same budget and config "
        "are skipped, interrupted ones resumed, ones finished at fewer steps trained on (with their checkpoint); "
        "a folder holding another run (other config, or a budget it cannot reach) stops the sweep before any "
        "work, unless --restart.",
    )
    p.add_argument("--tasks", nargs="+", required=True, help="task ids (space- or comma-separated)")
    p.add_argument("--seeds", default="0-4", help="e.g. 0-4 or 0,3,7 (default 0-4)")
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--out", required=True)
    p.add_argument("--workers", type=int, default=1, help="local runs at a time (default 1)")
    p.add_argument("--ray", metavar="ADDRESS", help="run on Ray: a cluster address, 'auto', or 'local'")
    p.add_argument(
        "--restart",
        action="store_true",
        help="discard the folders that hold another run than asked for and train those from scratch",
    )
    _add_config_options(p)
    p.set_defaults(run=_sweep)

    baselines = commands.add_parser(
        "baselines",
        help="the committed reference results",
        description="Gather finished runs into baselines/ and plot and tabulate them.",
    )
    sub = baselines.add_subparsers(dest="baselines_command", required=True, metavar="BASELINES_COMMAND")
    p = sub.add_parser("collect", help="copy finished runs into baselines/", description="Copy results and policies.")
    p.add_argument("runs", help="a sweep's output folder (<task>/seed<S>/result.json)")
    p.add_argument("--baselines", default="baselines", help="destination (default baselines)")
    p.set_defaults(run=_baselines_collect)
    p = sub.add_parser("report", help="learning curves and the results table", description="Plot and tabulate.")
    p.add_argument("--results", default="baselines/results")
    p.add_argument("--out", default="baselines")
    p.set_defaults(run=_baselines_report)


def _add_bench_options(p: argparse.ArgumentParser) -> None:
    from kpbench.timing import LOADS

    p.add_argument(
        "--tasks",
        nargs="+",
        default=["cheetah-joints", "walker-joints", "cheetah-true-kp", "walker-true-kp", "cheetah-learned-kp"],
    )
    p.add_argument("--iterations", type=int, default=5, help="PPO updates per case (4,000 steps each)")
    p.add_argument(
        "--threads", type=int, nargs="+", default=[1, 2], help="torch thread counts of the update to compare"
    )
    p.add_argument(
        "--load",
        nargs="+",
        choices=LOADS,
        default=list(LOADS),
        help="idle, and/or busy: another process spinning on one core throughout (default: both)",
    )
    clitools.add_json_option(p, "table")


BENCHMARK = clitools.Benchmark(
    "train",
    help="PPO training throughput per task",
    description="Env steps/s of PPO training per task, split into rollout and update time, beside the env "
    "alone in the same run; on an idle machine and with another process holding one core, for each torch "
    "thread count of the update.",
    add_options=_add_bench_options,
    run=_train_bench,
)
