"""The detector commands of ``kpbench``: ``detector train|eval|video`` and ``bench detector``."""

from __future__ import annotations

import argparse
import functools
import json

from kpbench import clitools, options
from kpbench.detector.config import TrainConfig
from kpbench.errors import InvalidArgumentError
from kpbench.fileio import write_json_atomic


def _train(args: argparse.Namespace) -> None:
    from kpbench.detector.train import train

    config = options.from_namespace(TrainConfig, args)
    card = train(config)
    print(json.dumps(card["quality"]["error_pct_of_width"], indent=2))
    print(f"wrote {config.out}/detector.safetensors and detector.json")


def _splits(items: list[str]) -> dict[str, str]:
    """``--split NAME=DATASET`` items -> {NAME: DATASET}."""
    splits = {}
    for item in items:
        name, sep, dataset = item.partition("=")
        if not sep or not name or not dataset:
            example = "policy=walker-black-policy-3k-v1"
            raise InvalidArgumentError(f"--split {item!r}: expected NAME=DATASET, e.g. {example}")
        splits[name] = dataset
    return splits


def _eval(args: argparse.Namespace) -> None:
    from kpbench.datasets import resolve
    from kpbench.datasets.reader import KeypointFrames
    from kpbench.detector import evaluate
    from kpbench.observations import weights

    splits = _splits(args.split)
    detector, _ = weights.load(args.weights)
    path = resolve(args.dataset)
    splits = {name: resolve(dataset) for name, dataset in splits.items()}
    report = evaluate.quality(detector, path, splits, resolve(args.test_dataset) if args.test_dataset else None)
    names = KeypointFrames(path, "train").info()["keypoint_names"]

    clitools.print_table(evaluate.table(report, names), args.json, functools.partial(write_json_atomic, data=report))


def _video(args: argparse.Namespace) -> None:
    from kpbench import media
    from kpbench.detector import pictures
    from kpbench.observations import weights

    detector, _ = weights.load(args.weights)
    episode = pictures.episode_frames(detector, args.task, steps=args.steps, seed=args.seed)
    media.save_mp4(args.out, episode.frames, episode.fps)
    print(f"wrote {args.out}")


def _bench(args: argparse.Namespace) -> None:
    from kpbench.detector import bench

    rows = bench.run(args.domains or clitools.domain_names(), args.seconds, args.envs)
    clitools.print_table(bench.table(rows), args.json, lambda path: bench.write_json(rows, path, args.seconds))


def add_commands(commands: argparse._SubParsersAction) -> None:
    """Adds the ``detector`` group to the ``kpbench`` command."""
    detector = commands.add_parser(
        "detector",
        help="train and evaluate the unsupervised keypoint detector",
        description="The unsupervised keypoint detector (Jakab et al. 2018).",
    )
    sub = detector.add_subparsers(dest="detector_command", required=True, metavar="DETECTOR_COMMAND")
    p = sub.add_parser("train", help="train a detector on a dataset", description="Train (or resume) a detector.")
    options.add_arguments(p, TrainConfig)
    p.set_defaults(run=_train)

    p = sub.add_parser(
        "eval",
        help="keypoint quality beside three controls",
        description="Linear-regression keypoint error (% of width) on the test split, beside "
        "the mean-pose, random-init and PCA-20 controls, and on any other frames (--split: policy rollouts, "
        "held-out backgrounds); coverage of each true keypoint; jitter; held-out reconstruction loss.",
    )
    p.add_argument("weights", help="a trained detector's folder, or its detector.safetensors")
    p.add_argument("--dataset", required=True, help="catalogue name or .h5 file")
    p.add_argument(
        "--test-dataset",
        help="score on all of this file instead of --dataset's test split (e.g. frames on held-out textures); "
        "the regressor is still fitted on --dataset's train split",
    )
    p.add_argument(
        "--split",
        action="append",
        default=[],
        metavar="NAME=DATASET",
        help="also score on all of DATASET (e.g. policy rollouts, held-out textures): with the train split's "
        "linear map (row NAME), and cross-fitted, the map fitted and tested on disjoint halves of its "
        "episodes (row 'NAME (cross-fitted)'); repeatable",
    )
    clitools.add_json_option(p, "report")
    p.set_defaults(run=_eval)

    p = sub.add_parser(
        "video",
        help="an episode with the learned keypoints drawn on it",
        description="Random actions in TASK, the detector's keypoints on every frame, as MP4.",
    )
    p.add_argument("weights", help="a trained detector's folder, or its detector.safetensors")
    p.add_argument("--task", required=True, help="task id whose frames to show, e.g. walker-pixels")
    p.add_argument("--out", required=True, help="output FILE.mp4")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(run=_video)


def _add_bench_options(p: argparse.ArgumentParser) -> None:
    domains = clitools.LazyChoices(clitools.domain_names)
    p.add_argument("--domains", nargs="+", metavar="DOMAIN", choices=domains)  # no help: argparse would list them
    p.add_argument("--seconds", type=float, default=2.0, help="timing per configuration (default 2)")
    p.add_argument("--envs", type=int, default=8, help="envs of the larger async vector env (default 8)")
    clitools.add_json_option(p)


BENCHMARK = clitools.Benchmark(
    "detector",
    help="detector and learned-kp env speed",
    description="Inference and training frames/s of each encoder, and learned-kp env steps/s beside "
    "the pixels env (single, async x2, async xN), measured in the same run; --domains picks robots "
    "(default: both).",
    add_options=_add_bench_options,
    run=_bench,
)
