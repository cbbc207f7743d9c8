"""The dataset commands of ``kpbench``: ``data collect|list|get|verify|publish`` and ``bench data``."""

from __future__ import annotations

import argparse
import json

from kpbench import clitools

CATALOGUE_HELP = "catalogue JSON to use instead of kpbench's own"


def _collect(args: argparse.Namespace) -> None:
    from kpbench import datasets
    from kpbench.fileio import file_sha256

    plan = datasets.Plan(
        args.id, args.frames, tuple(args.source), args.seed, args.episode_steps, args.shards, args.noise
    )
    path = datasets.collect(plan, args.out, processes=args.processes)  # verified in full before it appears
    sha256 = file_sha256(path)
    print(f"wrote {path} ({plan.frames} frames, {path.stat().st_size / 1e6:.1f} MB, sha256 {sha256})")


def _list(args: argparse.Namespace) -> None:
    from kpbench.datasets import catalogue

    entries = catalogue.load(args.catalogue)
    print(f"{'name':26} {'frames':>7} {'size':>9}  {'cached':7} collect command")
    for entry in entries.values():
        cached = "yes" if catalogue.cache_path(entry.name).exists() else "no"
        print(f"{entry.name:26} {entry.frames:7d} {entry.size / 1e6:7.1f}MB  {cached:7} {entry.collect_command}")
    print(f"cache: {catalogue.cache_dir()}")


def _get(args: argparse.Namespace) -> None:
    from kpbench import datasets

    print(datasets.get(args.name, generate=args.generate, catalogue_path=args.catalogue))


def _verify(args: argparse.Namespace) -> None:
    from kpbench import datasets

    print(json.dumps(datasets.verify(args.file, catalogue_path=args.catalogue), indent=2))


def _publish(args: argparse.Namespace) -> None:
    from kpbench import datasets

    print(json.dumps(datasets.publish(args.file, tuple(args.url)), indent=2))


def _bench(args: argparse.Namespace) -> None:
    from kpbench.datasets import bench

    rows = bench.run(args.frames)
    clitools.print_table(bench.table(rows), args.json, lambda path: bench.write_json(rows, path))


def add_commands(commands: argparse._SubParsersAction) -> None:
    """Adds the ``data`` group to the ``kpbench`` command."""
    data = commands.add_parser(
        "data",
        help="collect, list, download, verify and publish keypoint datasets",
        description="HDF5 keypoint datasets: frames, true keypoints and state.",
    )
    sub = data.add_subparsers(dest="data_command", required=True, metavar="DATA_COMMAND")

    p = sub.add_parser(
        "collect",
        help="collect a dataset from a task",
        description="Collect frames, true keypoints "
        "and state from TASK_ID into one HDF5 file, in parallel, written atomically.",
    )
    p.add_argument("id", help="task id: its domain and background (and, for policy sources, its observation)")
    p.add_argument("--frames", type=int, default=10000, help="frames in all (default 10000)")
    p.add_argument(
        "--source",
        action="append",
        required=True,
        help="random, pose or policy:PATH.onnx; repeat to mix (frames split equally)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of everything but GL output (default 0)")
    p.add_argument("--out", required=True, help="output FILE.h5")
    p.add_argument("--episode-steps", type=int, default=250, help="frames per episode (default 250)")
    p.add_argument("--shards", type=int, default=2, help="fixed split of the work; part of the result (default 2)")
    p.add_argument("--noise", type=float, default=0.3, help="action noise std of policy sources (default 0.3)")
    p.add_argument("--processes", type=int, help="worker processes (default: one per core, at most --shards)")
    p.set_defaults(run=_collect)

    p = sub.add_parser("list", help="the standard datasets", description="List the catalogue and what is cached.")
    p.add_argument("--catalogue", help=CATALOGUE_HELP)
    p.set_defaults(run=_list)

    p = sub.add_parser(
        "get",
        help="download (or generate) a standard dataset into the cache",
        description="Download NAME into $KPBENCH_HOME (default ~/.cache/kpbench), verified before "
        "it appears; $KPBENCH_DATA_URL names a mirror.",
    )
    p.add_argument("name")
    p.add_argument("--generate", action="store_true", help="collect it locally where no URL answers")
    p.add_argument("--catalogue", help=CATALOGUE_HELP)
    p.set_defaults(run=_get)

    p = sub.add_parser(
        "verify",
        help="check a file's schema and checksums",
        description="Check schema, state digest, every frame's deflate checksum and, for a catalogue dataset, sha256.",
    )
    p.add_argument("file")
    p.add_argument("--catalogue", help=CATALOGUE_HELP)
    p.set_defaults(run=_verify)

    p = sub.add_parser(
        "publish",
        help="print the catalogue entry for a file",
        description="Print the catalogue entry (sha256, size, frames, attributes) of a verified file.",
    )
    p.add_argument("file")
    p.add_argument("--url", action="append", default=[], help="a URL the file will be served from (repeatable)")
    p.set_defaults(run=_publish)

    BENCHMARK.add_old_spelling(sub, "bench", "kpbench data bench")


def _add_bench_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frames", type=int, default=10000, help="frames of the benchmark file (default 10000)")
    clitools.add_json_option(p)


BENCHMARK = clitools.Benchmark(
    "data",
    help="collection and reading speed, and file size",
    description="Collection frames/s, random-access minibatch reading frames/s, file size.",
    add_options=_add_bench_options,
    run=_bench,
)
