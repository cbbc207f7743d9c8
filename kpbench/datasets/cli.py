"""The dataset commands of ``kpbench``: ``data collect|list|get|verify|export|publish`` and ``bench data``."""

from __future__ import annotations

import argparse
import json

from kpbench import clitools

# kpbench.aligned.OBSERVATIONS, spelled out: the parser is built without importing the envs.
OBSERVATIONS = ("joints", "true_kp", "learned_kp", "pixels")

CATALOGUE_HELP = "catalogue JSON to use instead of kpbench's own"
DEFAULT_EPISODE_FRAMES = 250


def _collect(args: argparse.Namespace) -> None:
    from kpbench import datasets
    from kpbench.fileio import file_sha256

    if args.episodes is not None:
        plan = datasets.Plan.of_episodes(
            args.id, args.episodes, tuple(args.source), args.seed, args.episode_steps, args.shards, args.noise
        )
    else:
        steps = args.episode_steps or DEFAULT_EPISODE_FRAMES
        plan = datasets.Plan(
            args.id, args.frames or 10000, tuple(args.source), args.seed, steps, args.shards, args.noise
        )
    path = datasets.collect(plan, args.out, processes=args.processes)  # verified in full before it appears
    sha256 = file_sha256(path)
    print(f"wrote {path} ({plan.frames} frames, {path.stat().st_size / 1e6:.1f} MB, sha256 {sha256})")


def _list(args: argparse.Namespace) -> None:
    from kpbench.datasets import catalogue

    entries = catalogue.load(args.catalogue)
    width = max([26, *map(len, entries)])
    print(f"{'name':{width}} {'frames':>7} {'size':>9} {'return':>7}  {'cached':7} collect command")
    for entry in entries.values():
        cached = "yes" if catalogue.cache_path(entry.name).exists() else "no"
        mean = "-" if entry.mean_return is None else f"{entry.mean_return:.1f}"
        print(
            f"{entry.name:{width}} {entry.frames:7d} {entry.size / 1e6:7.1f}MB {mean:>7}  {cached:7} "
            f"{entry.collect_command}"
        )
    print(f"cache: {catalogue.cache_dir()}")


def _get(args: argparse.Namespace) -> None:
    from kpbench import datasets

    print(datasets.get(args.name, generate=args.generate, catalogue_path=args.catalogue))


def _verify(args: argparse.Namespace) -> None:
    from kpbench import datasets

    print(json.dumps(datasets.verify(args.file, catalogue_path=args.catalogue), indent=2))


def _publish(args: argparse.Namespace) -> None:
    from kpbench import datasets
    from kpbench.errors import InvalidArgumentError

    paths = [datasets.resolve(name) for name in args.file]
    if args.out is None:
        if len(paths) != 1 or args.url_base:
            raise InvalidArgumentError("give --out DIR to publish several files or to use --url-base")
        print(json.dumps(datasets.publish(paths[0], tuple(args.url)), indent=2))
        return
    if args.url:
        raise InvalidArgumentError("with --out, give the host's folder as --url-base URL, not --url")
    from kpbench.datasets import publishing

    entries = publishing.publish_folder(paths, args.out, args.url_base)
    size = sum(entry["size"] for entry in entries)
    print(
        f"wrote {args.out}: {len(entries)} dataset(s), {size / 1e6:.1f} MB, with cards, SHA256SUMS and catalogue.json"
    )


def _export(args: argparse.Namespace) -> None:
    from kpbench import datasets
    from kpbench.datasets import minari_export

    if args.split == "train+test":
        paths = minari_export.export_splits(
            datasets.resolve(args.dataset), args.minari, args.observations, data_format=args.data_format
        )
        ids = [args.minari, minari_export.held_out_id(args.minari)]
    else:
        episodes = datasets.load(args.dataset, split=args.split, kind="episodes", observations=args.observations)
        paths, ids = [minari_export.export(episodes, args.minari, data_format=args.data_format)], [args.minari]
    from minari import load_dataset

    for dataset_id, path in zip(ids, paths):
        print(f"wrote Minari dataset {dataset_id} ({load_dataset(dataset_id).total_episodes} episodes) to {path}")
    print(f"read it with: minari.load_dataset({args.minari!r}); `minari show {args.minari}` describes it")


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
    size = p.add_mutually_exclusive_group()
    size.add_argument(
        "--frames", type=int, help="frames in all (default 10000); the last episode of a share may be short"
    )
    size.add_argument(
        "--episodes",
        type=int,
        help="N whole episodes instead, every one of --episode-steps frames (default there: the task's whole episode)",
    )
    p.add_argument(
        "--source",
        action="append",
        required=True,
        help="random, held (random actions kept 5-20 steps), pose, pose:full-pitch or policy:PATH.onnx[@NOISE]; "
        "repeat to mix (frames split equally)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of everything but GL output (default 0)")
    p.add_argument("--out", required=True, help="output FILE.h5")
    p.add_argument(
        "--episode-steps",
        type=int,
        metavar="FRAMES",
        help=f"frames per episode, T + 1 for T steps (default {DEFAULT_EPISODE_FRAMES}; with --episodes, 1001 "
        "for a 1000-step task)",
    )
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
        "export",
        help="write a dataset's episodes as a Minari dataset",
        description="Write the episodes of NAME (a catalogue dataset in the cache) or FILE.h5 as Minari "
        "dataset DATASET_ID in $MINARI_DATASETS_PATH (default ~/.minari/datasets): a Dict of the "
        "observations asked for, actions, rewards, terminations, truncations, the true 2D keypoints in "
        "infos, the env spec (recover_environment() gives the kpbench env back), each episode's split "
        "and reference scores for minari.get_normalized_score. One observation is stored as its Box.",
    )
    p.add_argument("dataset", metavar="NAME|FILE", help="a catalogue dataset's name or a .h5 file")
    p.add_argument("--minari", required=True, metavar="DATASET_ID", help="e.g. kpbench/walker-black/expert-v0")
    p.add_argument(
        "--observations",
        nargs="+",
        choices=list(OBSERVATIONS),
        default=list(OBSERVATIONS),
        help="observations to include (default all four; one is stored as its Box, several as a Dict)",
    )
    p.add_argument(
        "--split",
        choices=["train+test", "train", "test", "all"],
        default="train+test",
        help="train+test (default): the train episodes as DATASET_ID, the held-out ones as its -test twin "
        "(kpbench/walker-black/expert-test-v0); else one dataset of that split",
    )
    p.add_argument("--data-format", choices=["hdf5", "arrow"], default="hdf5", help="Minari's backend (default hdf5)")
    p.set_defaults(run=_export)

    p = sub.add_parser(
        "publish",
        help="a folder ready to upload, or one file's catalogue entry",
        description="With --out DIR: verify each file and write DIR with the files, their dataset cards "
        "(NAME.md, YAML front matter), SHA256SUMS and catalogue.json (entries with URLs under "
        "--url-base). Without: print the catalogue entry of one verified file.",
    )
    p.add_argument("file", nargs="+", metavar="NAME|FILE", help="catalogue names (in the cache) or .h5 files")
    p.add_argument("--out", help="the folder to write (new or empty)")
    p.add_argument("--url-base", help="the URL the folder will be served from, e.g. https://host/kpbench/")
    p.add_argument("--url", action="append", default=[], help="without --out: a URL of the file (repeatable)")
    p.set_defaults(run=_publish)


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
