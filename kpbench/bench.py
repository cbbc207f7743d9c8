"""``kpbench bench env``: env steps/s of every observation type and background, beside the raw
dm_control loops measured in the same run; and ``kpbench bench cli``: the CPU time of the commands
that should answer at once."""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Iterable

import numpy as np
from tqdm import tqdm

from kpbench import glbackend, registry, timing
from kpbench.backgrounds import BACKGROUNDS
from kpbench.loops import async_loop, random_actions, single_loop
from kpbench.observations import PROVIDERS
from kpbench.tasks import DOMAINS
from kpbench.timing import REPEATS

RAW = "dm_control"
RAW_RENDER = "dm_control + physics.render"


@dataclasses.dataclass
class Row:
    """One measured configuration: its rate and the rate over the raw loops of its domain."""

    domain: str
    config: str
    mode: str  # "single" or "async x2"
    steps_per_s: float
    vs_raw: float = float("nan")
    vs_raw_render: float = float("nan")
    vs_single: float = float("nan")  # async rows: speed-up over the same config in one process


# The raw loops run in a fresh interpreter that never imports kpbench, with the caller's own
# environment (minus what kpbench set for itself): dm_control exactly as a user gets it. The
# timing loop is kpbench.timing's own, loaded from its file without the package.
_RAW_LOOP = """
import importlib.util, sys
import numpy as np
from dm_control import suite
timing_file, domain, task, camera = sys.argv[1:5]
seconds, render, repeats, size = float(sys.argv[5]), sys.argv[6] == "1", int(sys.argv[7]), int(sys.argv[8])
spec = importlib.util.spec_from_file_location("kpbench_timing", timing_file)
timing = sys.modules[spec.name] = importlib.util.module_from_spec(spec)
spec.loader.exec_module(timing)
env = suite.load(domain, task, task_kwargs={"random": 0})
env.reset()
actions = np.random.default_rng(0).uniform(-1, 1, (1000, *env.action_spec().shape)).astype(np.float32)
def step(i):
    if env.step(actions[i % 1000]).last():
        env.reset()
    if render:
        env.physics.render(size, size, camera_id=camera)
print(timing.rates([(step, 1)], seconds, repeats)[0])
"""


def raw_dm_control(domain: str, seconds: float, render: bool) -> float:
    """Steps/s of dm_control's own env of ``domain`` (rendering each step's frame, at kpbench's
    frame size, if ``render``), measured in a fresh interpreter that never imports kpbench."""
    module = DOMAINS[domain]
    size = registry.spec(f"{domain}-pixels").render.width
    environment = {k: v for k, v in os.environ.items() if k not in glbackend.SET_BY_KPBENCH}
    result = subprocess.run(
        [
            sys.executable,
            "-c",
            _RAW_LOOP,
            timing.__file__,
            domain,
            module.suite_task,
            module.camera,
            str(seconds),
            "1" if render else "0",
            str(REPEATS),
            str(size),
        ],
        capture_output=True,
        text=True,
        env=environment,
        check=False,
    )
    if result.returncode != 0:
        raise RuntimeError(f"raw dm_control loop failed: {result.stderr.strip().splitlines()[-1:]}")
    return float(result.stdout.strip().splitlines()[-1])


def run(
    domains: Iterable[str] = tuple(DOMAINS),
    observations: Iterable[str] = tuple(PROVIDERS),
    backgrounds: Iterable[str] = tuple(BACKGROUNDS),
    seconds: float = 2.0,
    vector: bool = True,
) -> list[Row]:
    """A row per configuration and mode, after the raw dm_control rows of each domain. The raw
    loops run before and after the rest (the best of the two counts), and each config's single
    and async envs take turns."""
    domains, observations, backgrounds = list(domains), list(observations), list(backgrounds)
    configs = [(d, f"{o}-{b}") for d in domains for o in observations for b in backgrounds]
    raw: dict[tuple[str, str], float] = {}
    rows = []
    # Closed on the way out, an error too, so that a message after it starts on its own line.
    with tqdm(total=4 * len(domains) + len(configs), desc="kpbench bench", unit="config") as progress:

        def measure_raw() -> None:
            for domain in domains:
                for mode in (RAW, RAW_RENDER):
                    rate = raw_dm_control(domain, seconds, render=mode == RAW_RENDER)
                    raw[(domain, mode)] = max(raw.get((domain, mode), 0.0), rate)
                    progress.update()

        measure_raw()
        for domain, config in configs:
            made = [single_loop(f"{domain}-{config}")] + ([async_loop(f"{domain}-{config}")] if vector else [])
            measured = timing.rates([loop for _, loop in made], seconds)
            for (env, _), rate, mode in zip(made, measured, ("single", "async x2")):
                env.close()
                rows.append(Row(domain, config, mode, rate))
            progress.update()
        measure_raw()
    rows = [Row(d, m, "single", raw[(d, m)]) for d in domains for m in (RAW, RAW_RENDER)] + rows
    single = {(r.domain, r.config): r.steps_per_s for r in rows if r.mode == "single"}
    for row in rows:
        row.vs_raw = row.steps_per_s / raw[(row.domain, RAW)]
        row.vs_raw_render = row.steps_per_s / raw[(row.domain, RAW_RENDER)]
        if row.mode != "single":
            row.vs_single = row.steps_per_s / single[(row.domain, row.config)]
    return rows


def table(rows: list[Row]) -> str:
    """The rows as a fixed-width text table."""
    lines = [
        f"{'domain':8} {'config':32} {'mode':9} {'steps/s':>9} {'vs raw':>7} {'vs raw+render':>13} {'vs single':>9}",
        "-" * 93,
    ]
    for r in rows:
        lines.append(
            f"{r.domain:8} {r.config:32} {r.mode:9} {r.steps_per_s:9.0f} {r.vs_raw:7.2f} {r.vs_raw_render:13.2f}"
            + (f" {r.vs_single:9.2f}" if r.mode != "single" else "")
        )
    return "\n".join(lines)


def write_json(rows: list[Row], path: str, seconds: float, steal: float) -> None:
    """Writes the rows of ``run`` as the bench's JSON report (``timing.write_report``)."""
    timing.write_report(
        path,
        [dataclasses.asdict(r) for r in rows],
        seconds_per_config=seconds,
        repeats=REPEATS,
        cpu_steal_fraction=steal,
        mujoco_gl=os.environ.get("MUJOCO_GL"),
    )


# ``kpbench bench cli``: the CPU time of each command that should answer at once, each in a fresh
# interpreter as a user runs it, measured by the kernel's accounting of the child (user + system:
# what waiting for it costs on idle cores; wall time on busy cores is longer and is shown too).
CLI_FLOORS = (
    ("python -c pass", ["-c", "pass"]),
    ("python -c 'import gymnasium'", ["-c", "import gymnasium"]),
    ("python -c 'import kpbench'", ["-c", "import kpbench"]),
)
HELP_TARGET_S = 0.3  # --version, --help and every COMMAND --help
QUERY_TARGET_S = 1.0  # list and info
_COMMANDS = (
    "import json, sys; from kpbench import cli, clitools; "
    "json.dump(clitools.command_paths(cli.build_parser()), sys.stdout)"
)


@dataclasses.dataclass
class CliRow:
    """One command line: its CPU seconds (best and median of the repeats) and wall seconds."""

    command: str
    target_s: float | None
    cpu_s: float
    cpu_median_s: float
    wall_s: float


def child_seconds(arguments: list[str]) -> tuple[float, float]:
    """(CPU seconds, wall seconds) of ``python ARGUMENTS`` run to its end, output discarded."""
    start = time.perf_counter()
    child = subprocess.Popen([sys.executable, *arguments], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - start
    child.returncode = os.waitstatus_to_exitcode(status)
    if child.returncode != 0:
        raise RuntimeError(f"`python {' '.join(arguments)}` exited {child.returncode}")
    return usage.ru_utime + usage.ru_stime, wall


def cli_lines(task_id: str = "walker-learned-kp") -> list[tuple[str, list[str], float | None]]:
    """(label, python arguments, target) of the floors, ``--version``, ``--help``, every
    ``COMMAND --help``, ``list`` and ``info TASK_ID``."""
    listed = subprocess.run([sys.executable, "-c", _COMMANDS], capture_output=True, text=True, check=True)
    commands = [["--version"], ["--help"], *([*c, "--help"] for c in json.loads(listed.stdout))]
    lines = [(label, arguments, None) for label, arguments in CLI_FLOORS]
    lines += [(f"kpbench {' '.join(c)}", ["-m", "kpbench.cli", *c], HELP_TARGET_S) for c in commands]
    for command in (["list"], ["info", task_id]):
        lines.append((f"kpbench {' '.join(command)}", ["-m", "kpbench.cli", *command], QUERY_TARGET_S))
    return lines


def run_cli(repeats: int = 5, task_id: str = "walker-learned-kp") -> list[CliRow]:
    """A row per line of ``cli_lines``, each run ``repeats`` times in turn with the others (so
    that a burst of load elsewhere spreads over all of them), after one warm-up run of each
    (which also fills the model-sizes cache that ``list`` reads)."""
    lines = cli_lines(task_id)
    for _, arguments, _ in lines:
        child_seconds(arguments)
    measured: list[list[tuple[float, float]]] = [[] for _ in lines]
    for _ in tqdm(range(repeats), desc="kpbench bench cli", unit="round"):
        for times, (_, arguments, _) in zip(measured, lines):
            times.append(child_seconds(arguments))
    rows = []
    for (label, _, target), times in zip(lines, measured):
        cpu = [c for c, _ in times]
        rows.append(CliRow(label, target, min(cpu), statistics.median(cpu), min(w for _, w in times)))
    return rows


def cli_table(rows: list[CliRow]) -> str:
    """The rows as a fixed-width text table, each command against its target."""
    width = max(len(r.command) for r in rows)
    lines = [f"{'command':{width}} {'CPU s':>6} {'median':>6} {'wall s':>6} {'target':>6}", "-" * (width + 30)]
    for r in rows:
        verdict = "" if r.target_s is None else f" {r.target_s:6.1f} {'ok' if r.cpu_s < r.target_s else 'OVER'}"
        lines.append(f"{r.command:{width}} {r.cpu_s:6.3f} {r.cpu_median_s:6.3f} {r.wall_s:6.3f}{verdict}")
    return "\n".join(lines)


def write_cli_json(rows: list[CliRow], path: str, repeats: int, steal: float) -> None:
    """Writes the rows of ``run_cli`` as the bench's JSON report (``timing.write_report``)."""
    timing.write_report(
        path, [dataclasses.asdict(r) for r in rows], repeats=repeats, cpu_steal_fraction=steal, cpus=os.cpu_count()
    )


# -- the targets: kpbench's envs against the floors they are held to, in this process --------

DM_STEP = "dm_control Environment.step"
RENDER_FLOOR = "physics + mjr_render + mjr_readPixels"
# (loop, the loop it is held to, the least ratio it should reach): issue 29's targets.
TARGETS = (
    ("joints", DM_STEP, 1.0),
    ("true-kp", DM_STEP, 1.0),
    ("pixels", RENDER_FLOOR, 0.95),
    ("learned-kp", "pixels", 0.7),
)


@dataclasses.dataclass
class TargetRow:
    """One loop of one domain under one load, and its ratio over the loop it is held to."""

    domain: str
    load: str
    loop: str
    steps_per_s: float
    baseline: str = ""
    vs_baseline: float = float("nan")
    target: float = float("nan")
    load_average: float = float("nan")  # the 1-minute load average after the domain's timings

    @property
    def met(self) -> bool | None:
        """Whether the ratio reaches its target (None for the baselines)."""
        return None if not self.baseline else bool(self.vs_baseline >= self.target)


def dm_control_step_loop(domain: str):
    """dm_control's own env of ``domain`` (``suite.load``) and a loop of its ``Environment.step``
    with kpbench's random actions, resetting when an episode ends, as a user of dm_control runs it."""
    from dm_control import suite

    from kpbench.robot import quiet_model_warnings

    with quiet_model_warnings():
        env = suite.load(domain, DOMAINS[domain].suite_task, task_kwargs={"random": 0})
    env.reset()
    actions = random_actions(env.action_spec().shape)

    def step(i: int) -> None:
        if env.step(actions[i % len(actions)]).last():
            env.reset()

    return env, (step, 1)


def render_floor_loop(domain: str):
    """The bare cost of a pixels step: MuJoCo steps on the pixels task's model (random controls)
    and a frame drawn and read back with kpbench's render settings, and nothing else
    (``Renderer.render_bare``). Returns the env that holds the model and renderer, and the loop."""
    import mujoco

    from kpbench.env import make

    env = make(f"{domain}-pixels")
    env.reset(seed=0)
    model, data, renderer, substeps = env._model, env._data, env._renderer, env._substeps
    actions = random_actions(env.action_space.shape).astype(np.float64)

    def step(i: int) -> None:
        data.ctrl[:] = actions[i % len(actions)]
        mujoco.mj_step(model, data, substeps)
        renderer.render_bare(data)

    return env, (step, 1)


def targets(domains: Iterable[str] = tuple(DOMAINS), seconds: float = 2.0, loads: Iterable[str] = timing.LOADS):
    """A ``TargetRow`` per domain, load and loop: dm_control's step, the render floor and
    kpbench's joints, true-kp, pixels and learned-kp envs of the domain, all taking turns in one
    ``timing.rates`` call, so that each ratio compares loops that saw the same moments."""
    loads, domains = list(loads), list(domains)
    rows: list[TargetRow] = []
    with tqdm(total=len(loads) * len(domains), desc="kpbench bench env --targets", unit="domain") as progress:
        for name in loads:
            for domain in domains:
                made = {DM_STEP: dm_control_step_loop(domain), RENDER_FLOOR: render_floor_loop(domain)}
                made.update({loop: single_loop(f"{domain}-{loop}") for loop, _, _ in TARGETS})
                try:
                    with timing.load(name):
                        measured = dict(zip(made, timing.rates([loop for _, loop in made.values()], seconds)))
                        average = os.getloadavg()[0]
                finally:
                    for env, _ in made.values():
                        env.close()
                rows += [
                    TargetRow(domain, name, loop, measured[loop], load_average=average)
                    for loop in (DM_STEP, RENDER_FLOOR)
                ]
                rows += [
                    TargetRow(domain, name, loop, measured[loop], base, measured[loop] / measured[base], least, average)
                    for loop, base, least in TARGETS
                ]
                progress.update()
    return rows


def targets_table(rows: list[TargetRow]) -> str:
    """The rows of ``targets`` as a fixed-width text table."""
    header = f"{'domain':8} {'load':5} {'loop':38} {'steps/s':>8} {'load avg':>8} {'ratio':>6} {'target':>6}  vs"
    lines = [header, "-" * (len(header) + 30)]
    for r in rows:
        ratio = f"{r.vs_baseline:6.2f} {r.target:6.2f}  {r.baseline}" + ("" if r.met else "  (below target)")
        lines.append(
            f"{r.domain:8} {r.load:5} {r.loop:38} {r.steps_per_s:8.0f} {r.load_average:8.2f} "
            + (ratio if r.baseline else "")
        )
    return "\n".join(lines)


def write_targets_json(rows: list[TargetRow], path: str, seconds: float, steal: float) -> None:
    """Writes the rows of ``targets`` as the bench's JSON report (``timing.write_report``)."""
    timing.write_report(
        path,
        [{**dataclasses.asdict(r), "met": r.met} for r in rows],
        seconds_per_loop=seconds,
        repeats=REPEATS,
        cpu_steal_fraction=steal,
        mujoco_gl=os.environ.get("MUJOCO_GL"),
    )
