"""The task commands of ``kpbench``: ``list``, ``info``, ``render`` and ``bench env``."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import kpbench
from kpbench import clitools
from kpbench.errors import InvalidArgumentError

# The registry, the observations and the domains (NumPy, Gymnasium) are imported by the commands
# that use them, not to declare the options: ``kpbench --help`` answers at once (tests/test_cli.py).

VIDEO_SUFFIXES = (".mp4",)
IMAGE_SUFFIXES = (".png",)


def _observations() -> list[str]:
    from kpbench.observations import PROVIDERS

    return list(PROVIDERS)


def _backgrounds() -> list[str]:
    from kpbench.backgrounds import BACKGROUNDS

    return list(BACKGROUNDS)


def _list(args: argparse.Namespace) -> None:
    from kpbench import registry

    rows = []
    for task_id in kpbench.list_tasks(all_versions=args.all_versions):
        task = kpbench.spec(task_id)
        rows.append((task_id, task.domain, task.observation, task.background, registry.observation_shape(task)))
    if args.json:
        print(json.dumps([dict(zip(("id", "domain", "observation", "background", "shape"), r)) for r in rows]))
        return
    print(f"{'id':38} {'domain':8} {'observation':12} {'background':17} shape")
    for task_id, domain, observation, background, shape in rows:
        print(f"{task_id:38} {domain:8} {observation:12} {background:17} {shape}")


def _info(args: argparse.Namespace) -> None:
    # From the spec and the model's sizes alone, as the env makes them: no env, renderer or detector.
    import numpy as np
    from gymnasium import spaces

    from kpbench.observations import observation_space
    from kpbench.robot import model_sizes
    from kpbench.tasks import DOMAINS

    task = kpbench.spec(args.id)
    domain = DOMAINS[task.domain]
    described = task.describe()
    described.update(
        gym_id=task.gym_id,
        observation_space=str(observation_space(task)),
        action_space=str(spaces.Box(-1.0, 1.0, (model_sizes(task).actions,), np.float32)),
        keypoints=list(domain.keypoint_names),
        joint_positions=list(domain.joint_positions),
    )
    print(json.dumps(described, indent=2, default=str))


# ``render --policy reference``: per robot, the shipped joints policy (a file of the catalogue's
# standard datasets, shipped as package data) with the best final return in baselines/RESULTS.md,
# walker-joints-v0-seed3 (919) and cheetah-joints-v0-seed0 (514): a robot that walks or runs.
REFERENCE = "reference"
REFERENCE_POLICIES = {
    "cheetah": "dc395c2bfb5efc10bbf3c23996352f3faf651a12b84eb857db5097e9b001c40a",
    "walker": "0ddeb8db228db7db20f9c278e4eca0589d4d06f6e291ed25caabea2c0cc9ef24",
}


def _render(args: argparse.Namespace) -> None:
    from kpbench import media, rollout

    out = Path(args.out)
    if out.suffix.lower() not in VIDEO_SUFFIXES + IMAGE_SUFFIXES:
        raise InvalidArgumentError(f"--out {out}: the file must end in .png (last frame) or .mp4 (every frame)")
    if args.steps < 0:
        raise InvalidArgumentError(f"--steps must be >= 0, got {args.steps}")
    video = out.suffix.lower() in VIDEO_SUFFIXES
    picture = rollout.with_keypoints(args.scale, args.overlay_keypoints)
    progress = args.steps >= 50
    shown = dict(picture=picture, every_step=video, progress=progress)
    if args.policy is None:
        episode = rollout.random_rollout(args.id, args.steps, args.seed, **shown)
    else:
        policy, acts_on = _render_policy(args.policy, args.id)
        episode = rollout.policy_rollout(
            args.id, lambda o: policy(o)[0], args.steps, args.seed, acts_on=acts_on, **shown
        )
    if video:
        media.save_mp4(out, episode.frames, fps=episode.fps)
    else:
        media.save_png(out, episode.frames[-1])
    count = len(episode.frames)
    driver = "random actions" if args.policy is None else f"policy {args.policy}"
    print(f"wrote {out} ({count} frame{'s' if video else ''}, {episode.task_id}, {driver})")


def _render_policy(name: str, task_id: str):
    """The ``OnnxPolicy`` that ``--policy`` names (a file, or ``reference``) and the task whose
    observation it acts on: the one it was trained on, moved to ``task_id``'s background (a
    joints policy drives any observation's video of its robot), else ``task_id`` itself."""
    import numpy as np

    from kpbench import registry
    from kpbench.aligned import member_ids
    from kpbench.datasets.sources import shipped_policy
    from kpbench.evaluation import OnnxPolicy

    task = kpbench.spec(task_id)
    path = Path(name)
    if name == REFERENCE:
        shipped = shipped_policy(REFERENCE_POLICIES.get(task.domain, ""))
        if shipped is None:
            raise InvalidArgumentError(
                f"--policy reference: kpbench ships no reference policy of {task.domain}; give an .onnx file"
            )
        path = shipped
    policy = OnnxPolicy(path, name=name)
    acts_on = task.id
    if policy.trained_on is not None:
        trained = kpbench.spec(policy.trained_on)
        if trained.domain != task.domain:
            raise InvalidArgumentError(
                f"--policy {name}: trained on {trained.id}, another robot than {task.id}'s; give a {task.domain} policy"
            )
        acts_on = member_ids(task.domain, task.background, [trained.observation])[0]
    policy.check_task(acts_on, int(np.prod(registry.observation_shape(kpbench.spec(acts_on)))))
    return policy, acts_on


def _bench(args: argparse.Namespace) -> None:
    from kpbench import bench, timing

    args.domains = args.domains or clitools.domain_names()
    args.observations = args.observations or _observations()
    args.backgrounds = args.backgrounds or _backgrounds()
    before = timing.cpu_times()
    if args.targets:
        found = bench.targets(args.domains, seconds=args.seconds, loads=args.loads)
        steal = timing.steal_fraction(before, timing.cpu_times())
        table = bench.targets_table(found) + (
            f"\nratio: steps/s over the loop named, the loops taking turns in one process (best of {timing.REPEATS}); "
            f"CPU time stolen by the hypervisor: {steal:.1%}"
        )
        write = lambda path: bench.write_targets_json(found, path, args.seconds, steal)  # noqa: E731
        clitools.print_table(table, args.json, write)
        return
    rows = bench.run(args.domains, args.observations, args.backgrounds, seconds=args.seconds, vector=not args.no_vector)
    steal = timing.steal_fraction(before, timing.cpu_times())
    table = bench.table(rows) + (
        f"\nCPU time stolen by the hypervisor during the run: {steal:.1%} (timings are best of {timing.REPEATS})"
    )
    clitools.print_table(table, args.json, lambda path: bench.write_json(rows, path, args.seconds, steal))


def add_commands(commands: argparse._SubParsersAction) -> None:
    """Adds ``list``, ``info`` and ``render`` to the ``kpbench`` command."""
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
        description="Run random actions (or a policy's) and save the last frame (.png) or every frame (.mp4).",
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
    p.add_argument(
        "--policy",
        metavar="FILE.onnx|reference",
        help="act with this exported policy instead of random actions (deterministic, run by onnxruntime); "
        "a joints policy drives any observation's video of its robot; 'reference': the shipped joints "
        "policy of the task's robot",
    )
    p.set_defaults(run=_render)


def _add_bench_options(p: argparse.ArgumentParser) -> None:
    clitools.add_json_option(p)
    p.add_argument("--seconds", type=float, default=2.0, help="timing per configuration (default 2)")
    for option, metavar, names in (
        ("--domains", "DOMAIN", clitools.domain_names),
        ("--observations", "OBS", _observations),
        ("--backgrounds", "BACKGROUND", _backgrounds),
    ):
        choices = clitools.LazyChoices(names)
        p.add_argument(option, nargs="+", metavar=metavar, choices=choices)  # no help: argparse would list them
    p.add_argument("--no-vector", action="store_true", help="skip the async x2 vector envs")
    p.add_argument(
        "--targets",
        action="store_true",
        help="instead: in one process, joints and true-kp against dm_control's Environment.step, pixels against "
        "the bare render floor, learned-kp against pixels, with the ratio each should reach",
    )
    p.add_argument(
        "--loads",
        nargs="+",
        default=["idle", "busy"],
        choices=["idle", "busy"],
        help="with --targets: idle, and/or beside a process spinning on one core (default both)",
    )


BENCHMARK = clitools.Benchmark(
    "env",
    help="env steps/s against raw dm_control",
    description="Steps/s of raw dm_control, dm_control with its default render, and every kpbench "
    "observation x background, single env and async x2, with ratios. --domains, --observations and "
    "--backgrounds pick some (default: every one; `kpbench list` names them).",
    add_options=_add_bench_options,
    run=_bench,
)


def _bench_cli(args: argparse.Namespace) -> None:
    from kpbench import bench, timing

    if args.repeats < 1:
        raise InvalidArgumentError(f"--repeats must be >= 1, got {args.repeats}")
    before = timing.cpu_times()
    rows = bench.run_cli(args.repeats, args.id)
    steal = timing.steal_fraction(before, timing.cpu_times())
    table = bench.cli_table(rows) + (
        f"\nCPU s: user + system of the child, best of {args.repeats} (median beside it); "
        f"{os.cpu_count()} CPUs, {steal:.1%} of CPU time stolen by the hypervisor during the run"
    )
    if os.environ.get("PYTHONDONTWRITEBYTECODE"):
        table += "\nPYTHONDONTWRITEBYTECODE is set: every run compiled kpbench's modules again (an install does not)"
    clitools.print_table(table, args.json, lambda path: bench.write_cli_json(rows, path, args.repeats, steal))


def _add_bench_cli_options(p: argparse.ArgumentParser) -> None:
    clitools.add_json_option(p)
    p.add_argument("--repeats", type=int, default=5, help="runs of each command line (default 5)")
    p.add_argument("--id", default="walker-learned-kp", help="the task of `kpbench info` (default walker-learned-kp)")


CLI_BENCHMARK = clitools.Benchmark(
    "cli",
    help="CPU time of --version, --help, every COMMAND --help, list and info",
    description="CPU seconds (user + system) of each command that should answer at once, each in a fresh "
    "interpreter, beside the floors (Python alone, importing Gymnasium, importing kpbench) measured in the same run.",
    add_options=_add_bench_cli_options,
    run=_bench_cli,
)
