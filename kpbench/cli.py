"""The ``kpbench`` command. Each subcommand is a thin call into the library."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import kpbench
from kpbench import media, options, rollout
from kpbench.backgrounds import BACKGROUNDS
from kpbench.detector.config import TrainConfig
from kpbench.errors import KpbenchError
from kpbench.observations import PROVIDERS
from kpbench.tasks import DOMAINS

VIDEO_SUFFIXES = (".mp4",)
IMAGE_SUFFIXES = (".png",)


def _list(args: argparse.Namespace) -> None:
    rows = []
    for task_id in kpbench.list_tasks(all_versions=args.all_versions):
        task = kpbench.spec(task_id)
        env = kpbench.make(task_id)
        rows.append((task_id, task.domain, task.observation, task.background, env.observation_space.shape))
        env.close()
    if args.json:
        print(json.dumps([dict(zip(("id", "domain", "observation", "background", "shape"), r)) for r in rows]))
        return
    print(f"{'id':38} {'domain':8} {'observation':12} {'background':17} shape")
    for task_id, domain, observation, background, shape in rows:
        print(f"{task_id:38} {domain:8} {observation:12} {background:17} {shape}")


def _info(args: argparse.Namespace) -> None:
    task = kpbench.spec(args.id)
    env = kpbench.make(task.id)
    described = task.describe()
    described.update(
        gym_id=task.gym_id,
        observation_space=str(env.observation_space),
        action_space=str(env.action_space),
        keypoints=list(env.robot.keypoint_names),
        joint_positions=list(env.robot.joint_names),
    )
    env.close()
    print(json.dumps(described, indent=2, default=str))


def _render(args: argparse.Namespace) -> None:
    out = Path(args.out)
    if out.suffix.lower() not in VIDEO_SUFFIXES + IMAGE_SUFFIXES:
        raise KpbenchError(f"--out {out}: the file must end in .png (last frame) or .mp4 (every frame)")
    if args.steps < 0:
        raise KpbenchError(f"--steps must be >= 0, got {args.steps}")
    video = out.suffix.lower() in VIDEO_SUFFIXES
    picture = rollout.with_keypoints(args.scale, args.overlay_keypoints)
    progress = args.steps >= 50
    episode = rollout.random_rollout(args.id, args.steps, args.seed, picture, every_step=video, progress=progress)
    if video:
        media.save_mp4(out, episode.frames, fps=episode.fps)
    else:
        media.save_png(out, episode.frames[-1])
    count = len(episode.frames)
    print(f"wrote {out} ({count} frame{'s' if video else ''}, {episode.task_id})")


def _bench(args: argparse.Namespace) -> None:
    from kpbench import bench

    before = bench.cpu_times()
    rows = bench.run(args.domains, args.observations, args.backgrounds, seconds=args.seconds, vector=not args.no_vector)
    steal = bench.steal_fraction(before, bench.cpu_times())
    print(bench.table(rows))
    print(f"CPU time stolen by the hypervisor during the run: {steal:.1%} (timings are best of {bench.REPEATS})")
    if args.json:
        bench.write_json(rows, args.json, args.seconds, steal)
        print(f"wrote {args.json}")


def _data_collect(args: argparse.Namespace) -> None:
    from kpbench import datasets

    plan = datasets.Plan(
        args.id, args.frames, tuple(args.source), args.seed, args.episode_steps, args.shards, args.noise
    )
    path = datasets.collect(plan, args.out, processes=args.processes)
    report = datasets.verify(path)
    print(f"wrote {path} ({report['frames']} frames, {path.stat().st_size / 1e6:.1f} MB, sha256 {report['sha256']})")


def _data_list(args: argparse.Namespace) -> None:
    from kpbench.datasets import catalogue

    entries = catalogue.load(args.catalogue)
    print(f"{'name':26} {'frames':>7} {'size':>9}  {'cached':7} collect command")
    for entry in entries.values():
        cached = "yes" if catalogue.cache_path(entry.name).exists() else "no"
        print(f"{entry.name:26} {entry.frames:7d} {entry.size / 1e6:7.1f}MB  {cached:7} {entry.collect_command}")
    print(f"cache: {catalogue.cache_dir()}")


def _data_get(args: argparse.Namespace) -> None:
    from kpbench import datasets

    print(datasets.get(args.name, generate=args.generate, catalogue_path=args.catalogue))


def _data_verify(args: argparse.Namespace) -> None:
    from kpbench import datasets

    report = datasets.verify(args.file, catalogue_path=args.catalogue)
    print(json.dumps(report, indent=2))


def _data_publish(args: argparse.Namespace) -> None:
    from kpbench import datasets

    print(json.dumps(datasets.publish(args.file, tuple(args.url)), indent=2))


def _data_bench(args: argparse.Namespace) -> None:
    from kpbench.datasets import bench

    bench.main(args.frames, args.json)


def _add_data_commands(commands) -> None:
    data = commands.add_parser(
        "data",
        help="collect, list, download, verify and publish keypoint datasets",
        description="HDF5 keypoint datasets: frames, true keypoints and state.",
    )
    sub = data.add_subparsers(dest="data_command", required=True, metavar="DATA_COMMAND")
    catalogue_help = "catalogue JSON to use instead of kpbench's own"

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
    p.set_defaults(run=_data_collect)

    p = sub.add_parser("list", help="the standard datasets", description="List the catalogue and what is cached.")
    p.add_argument("--catalogue", help=catalogue_help)
    p.set_defaults(run=_data_list)

    p = sub.add_parser(
        "get",
        help="download (or generate) a standard dataset into the cache",
        description="Download NAME into $KPBENCH_HOME (default ~/.cache/kpbench), verified before "
        "it appears; $KPBENCH_DATA_URL names a mirror.",
    )
    p.add_argument("name")
    p.add_argument("--generate", action="store_true", help="collect it locally where no URL answers")
    p.add_argument("--catalogue", help=catalogue_help)
    p.set_defaults(run=_data_get)

    p = sub.add_parser(
        "verify",
        help="check a file's schema and checksums",
        description="Check schema, contents and, for a catalogue dataset, sha256.",
    )
    p.add_argument("file")
    p.add_argument("--catalogue", help=catalogue_help)
    p.set_defaults(run=_data_verify)

    p = sub.add_parser(
        "publish",
        help="print the catalogue entry for a file",
        description="Print the catalogue entry (sha256, size, frames, attributes) of a verified file.",
    )
    p.add_argument("file")
    p.add_argument("--url", action="append", default=[], help="a URL the file will be served from (repeatable)")
    p.set_defaults(run=_data_publish)

    p = sub.add_parser(
        "bench",
        help="collection and reading speed, and file size",
        description="Collection frames/s, random-access minibatch reading frames/s, file size.",
    )
    p.add_argument("--frames", type=int, default=10000, help="frames of the benchmark file (default 10000)")
    p.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    p.set_defaults(run=_data_bench)


def _detector_train(args: argparse.Namespace) -> None:
    from kpbench.detector.train import train

    config = options.from_namespace(TrainConfig, args)
    card = train(config)
    print(json.dumps(card["quality"]["error_pct_of_width"], indent=2))
    print(f"wrote {config.out}/detector.safetensors and detector.json")


def _detector_eval(args: argparse.Namespace) -> None:
    from kpbench.datasets import resolve
    from kpbench.datasets.reader import KeypointFrames
    from kpbench.detector import evaluate, weights

    detector, _ = weights.load(args.checkpoint)
    path = resolve(args.dataset)
    splits = {}
    for item in args.split:
        name, sep, dataset = item.partition("=")
        if not sep or not name or not dataset:
            raise KpbenchError(f"--split {item!r}: expected NAME=DATASET, e.g. policy=walker-black-policy-3k-v1")
        splits[name] = resolve(dataset)
    report = evaluate.quality(detector, path, splits, resolve(args.test_dataset) if args.test_dataset else None)
    names = KeypointFrames(path, "train").info()["keypoint_names"]
    print(evaluate.table(report, names))
    if args.json:
        from kpbench.fileio import atomic_path

        with atomic_path(args.json) as temporary:
            temporary.write_text(json.dumps(report, indent=2))
        print(f"wrote {args.json}")


def _detector_bench(args: argparse.Namespace) -> None:
    from kpbench.detector import bench

    rows = bench.run(args.domains, args.seconds, args.envs)
    print(bench.table(rows))
    if args.json:
        bench.write_json(rows, args.json, args.seconds)
        print(f"wrote {args.json}")


def _detector_video(args: argparse.Namespace) -> None:
    from kpbench.detector import pictures, weights

    detector, _ = weights.load(args.checkpoint)
    episode = pictures.episode_frames(detector, args.task, steps=args.steps, seed=args.seed)
    media.save_mp4(args.out, episode.frames, episode.fps)
    print(f"wrote {args.out}")


def _add_detector_commands(commands) -> None:
    detector = commands.add_parser(
        "detector",
        help="train and evaluate the unsupervised keypoint detector",
        description="The unsupervised keypoint detector (Jakab et al. 2018).",
    )
    sub = detector.add_subparsers(dest="detector_command", required=True, metavar="DETECTOR_COMMAND")
    p = sub.add_parser("train", help="train a detector on a dataset", description="Train (or resume) a detector.")
    options.add_arguments(p, TrainConfig)
    p.set_defaults(run=_detector_train)
    p = sub.add_parser(
        "eval",
        help="keypoint quality beside three controls",
        description="Linear-regression keypoint error (% of width) on the test split, beside "
        "the mean-pose, random-init and PCA-20 controls, and on any other frames (--split: policy rollouts, "
        "held-out backgrounds); coverage of each true keypoint; jitter; held-out reconstruction loss.",
    )
    p.add_argument("checkpoint", help="a trained detector's folder or detector.safetensors")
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
    p.add_argument("--json", metavar="FILE", help="also write the report as JSON")
    p.set_defaults(run=_detector_eval)
    p = sub.add_parser(
        "video",
        help="an episode with the learned keypoints drawn on it",
        description="Random actions in TASK, the detector's keypoints on every frame, as MP4.",
    )
    p.add_argument("checkpoint", help="a trained detector's folder or detector.safetensors")
    p.add_argument("--task", required=True, help="task id whose frames to show, e.g. walker-pixels")
    p.add_argument("--out", required=True, help="output FILE.mp4")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(run=_detector_video)
    p = sub.add_parser(
        "bench",
        help="detector and learned-kp env speed",
        description="Inference and training frames/s of each encoder, and learned-kp env steps/s beside "
        "the pixels env (single, async x2, async xN), measured in the same run.",
    )
    p.add_argument("--domains", nargs="+", default=list(DOMAINS), choices=list(DOMAINS))
    p.add_argument("--seconds", type=float, default=2.0, help="timing per configuration (default 2)")
    p.add_argument("--envs", type=int, default=8, help="envs of the larger async vector env (default 8)")
    p.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    p.set_defaults(run=_detector_bench)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="kpbench",
        description="kpbench: joints vs. true keypoints vs. learned keypoints on dm_control's cheetah and walker.",
    )
    parser.add_argument("--version", action="version", version=f"kpbench {kpbench.__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = commands.add_parser("list", help="list every task id", description="List every task id with its shape.")
    p.add_argument("--all-versions", action="store_true", help="include superseded versions")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(run=_list)

    p = commands.add_parser("info", help="show a task's spec", description="Print a task's full versioned spec.")
    p.add_argument("id", help="task id, e.g. walker-true-kp")
    p.set_defaults(run=_info)

    p = commands.add_parser(
        "render",
        help="render a task to PNG or MP4",
        description="Run random actions and save the last frame (.png) or every frame (.mp4).",
    )
    p.add_argument("id", help="task id, e.g. walker-true-kp")
    p.add_argument("--out", required=True, help="output FILE.png or FILE.mp4")
    p.add_argument("--steps", type=int, default=100, help="env steps to run (default 100)")
    p.add_argument("--seed", type=int, default=0, help="seed of the episode and the actions (default 0)")
    p.add_argument(
        "--overlay-keypoints",
        action="store_true",
        help="draw the keypoints, one colour each (on learned-kp ids: the detector's)",
    )
    p.add_argument("--scale", type=int, default=4, help="upscale factor of the saved frames (default 4)")
    p.set_defaults(run=_render)

    p = commands.add_parser(
        "bench",
        help="measure env steps/s against raw dm_control",
        description="Steps/s of raw dm_control, dm_control with its default render, and every kpbench "
        "observation x background, single env and async x2, with ratios.",
    )
    p.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    p.add_argument("--seconds", type=float, default=2.0, help="timing per configuration (default 2)")
    p.add_argument("--domains", nargs="+", default=list(DOMAINS), choices=list(DOMAINS))
    p.add_argument("--observations", nargs="+", default=list(PROVIDERS), choices=list(PROVIDERS))
    p.add_argument("--backgrounds", nargs="+", default=list(BACKGROUNDS), choices=list(BACKGROUNDS))
    p.add_argument("--no-vector", action="store_true", help="skip the async x2 vector envs")
    p.set_defaults(run=_bench)
    _add_data_commands(commands)
    _add_detector_commands(commands)
    from kpbench.rl.cli import add_commands as add_rl_commands

    add_rl_commands(commands)
    from kpbench.scoring.cli import add_commands as add_scoring_commands

    add_scoring_commands(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.run(args)
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0
    except (KpbenchError, ValueError, OSError) as error:
        print(f"kpbench {args.command}: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
