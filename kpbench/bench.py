"""``kpbench bench``: env steps/s of every observation type and background, beside the raw
dm_control loops measured in the same run."""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterable

import numpy as np
from tqdm import tqdm

from kpbench import glbackend, software
from kpbench.backgrounds import BACKGROUNDS
from kpbench.env import make
from kpbench.fileio import atomic_path
from kpbench.observations import PROVIDERS
from kpbench.tasks import DOMAINS
from kpbench.vector import make_vec

REPEATS = 5  # each rate is the best of this many timings: the VM's neighbours come and go
RAW = "dm_control"
RAW_RENDER = "dm_control + physics.render"


@dataclasses.dataclass
class Row:
    domain: str
    config: str
    mode: str  # "single" or "async x2"
    steps_per_s: float
    vs_raw: float = float("nan")
    vs_raw_render: float = float("nan")
    vs_single: float = float("nan")  # async rows: speed-up over the same config in one process


def rates(loops: list[tuple[Callable[[int], None], int]], seconds: float, repeats: int = REPEATS) -> list[float]:
    """Env steps per second of each ``(step, steps_per_call)`` loop: the best of ``repeats``
    timings of ``seconds / repeats`` each, the loops taking turns so that all of them see the
    same moments of a noisy machine."""
    chunk = 10
    done = [chunk] * len(loops)
    for step, _ in loops:
        for i in range(chunk):
            step(i)
    best = [0.0] * len(loops)
    for _ in range(repeats):
        for n, (step, steps_per_call) in enumerate(loops):
            count, start = 0, time.perf_counter()
            while (elapsed := time.perf_counter() - start) < seconds / repeats:
                for i in range(chunk):
                    step(done[n] + i)
                count += chunk
                done[n] += chunk
            best[n] = max(best[n], count * steps_per_call / elapsed)
    return best


def steal_fraction(before: list[int], after: list[int]) -> float:
    """Share of CPU time the hypervisor gave to other guests between two /proc/stat readings."""
    total = sum(after) - sum(before)
    return (after[7] - before[7]) / total if total > 0 else 0.0


def cpu_times() -> list[int]:
    try:
        with open("/proc/stat") as stat:
            return [int(x) for x in stat.readline().split()[1:]]
    except (OSError, ValueError, IndexError):
        return [0] * 10


def _actions(num: int, envs: int | None = None) -> np.ndarray:
    shape = (num, 6) if envs is None else (num, envs, 6)
    return np.random.default_rng(0).uniform(-1, 1, shape).astype(np.float32)


# The raw loops run in a fresh interpreter that never imports kpbench, with the caller's own
# environment (minus what kpbench set for itself): dm_control exactly as a user gets it.
_RAW_LOOP = """
import sys, time
import numpy as np
from dm_control import suite
domain, task, camera = sys.argv[1:4]
seconds, render, repeats = float(sys.argv[4]), sys.argv[5] == "1", int(sys.argv[6])
env = suite.load(domain, task, task_kwargs={"random": 0})
env.reset()
actions = np.random.default_rng(0).uniform(-1, 1, (1000, 6)).astype(np.float32)
def step(i):
    if env.step(actions[i % 1000]).last():
        env.reset()
    if render:
        env.physics.render(128, 128, camera_id=camera)
for i in range(10):
    step(i)
best, done = 0.0, 10
for _ in range(repeats):
    count, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds / repeats:
        for i in range(10):
            step(done + i)
        count += 10
        done += 10
    best = max(best, count / elapsed)
print(best)
"""


def raw_dm_control(domain: str, seconds: float, render: bool) -> float:
    module = DOMAINS[domain]
    environment = {k: v for k, v in os.environ.items() if k not in glbackend.SET_BY_KPBENCH}
    result = subprocess.run(
        [
            sys.executable,
            "-c",
            _RAW_LOOP,
            domain,
            module.suite_task,
            module.camera,
            str(seconds),
            "1" if render else "0",
            str(REPEATS),
        ],
        capture_output=True,
        text=True,
        env=environment,
        check=False,
    )
    if result.returncode != 0:
        raise RuntimeError(f"raw dm_control loop failed: {result.stderr.strip().splitlines()[-1:]}")
    return float(result.stdout.strip().splitlines()[-1])


def single_loop(task_id: str):
    env = make(task_id)
    env.reset(seed=0)
    actions = _actions(1000)

    def step(i: int) -> None:
        _, _, terminated, truncated, _ = env.step(actions[i % 1000])
        if terminated or truncated:
            env.reset()

    return env, (step, 1)


def async_loop(task_id: str, num_envs: int = 2):
    envs = make_vec(task_id, num_envs, "async")
    envs.reset(seed=0)
    actions = _actions(1000, num_envs)
    return envs, (lambda i: envs.step(actions[i % 1000]), num_envs)


def run(
    domains: Iterable[str] = tuple(DOMAINS),
    observations: Iterable[str] = tuple(PROVIDERS),
    backgrounds: Iterable[str] = tuple(BACKGROUNDS),
    seconds: float = 2.0,
    vector: bool = True,
) -> list[Row]:
    """Measures every configuration; the raw dm_control loops run before and after the rest
    (the best of the two counts), and each config's single and async envs take turns."""
    domains, observations, backgrounds = list(domains), list(observations), list(backgrounds)
    configs = [(d, f"{o}-{b}") for d in domains for o in observations for b in backgrounds]
    progress = tqdm(total=4 * len(domains) + len(configs), desc="kpbench bench", unit="config")
    raw: dict[tuple[str, str], float] = {}

    def measure_raw() -> None:
        for domain in domains:
            for mode in (RAW, RAW_RENDER):
                rate = raw_dm_control(domain, seconds, render=mode == RAW_RENDER)
                raw[(domain, mode)] = max(raw.get((domain, mode), 0.0), rate)
                progress.update()

    measure_raw()
    rows = []
    for domain, config in configs:
        made = [single_loop(f"{domain}-{config}")] + ([async_loop(f"{domain}-{config}")] if vector else [])
        measured = rates([loop for _, loop in made], seconds)
        for (env, _), rate, mode in zip(made, measured, ("single", "async x2")):
            env.close()
            rows.append(Row(domain, config, mode, rate))
        progress.update()
    measure_raw()
    progress.close()
    rows = [Row(d, m, "single", raw[(d, m)]) for d in domains for m in (RAW, RAW_RENDER)] + rows
    single = {(r.domain, r.config): r.steps_per_s for r in rows if r.mode == "single"}
    for row in rows:
        row.vs_raw = row.steps_per_s / raw[(row.domain, RAW)]
        row.vs_raw_render = row.steps_per_s / raw[(row.domain, RAW_RENDER)]
        if row.mode != "single":
            row.vs_single = row.steps_per_s / single[(row.domain, row.config)]
    return rows


def table(rows: list[Row]) -> str:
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


def machine() -> dict:
    """What a timing was measured on, for benchmark JSON files."""
    return {"platform": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version()}


def write_report(path: str, rows: list[dict], **settings) -> None:
    """A benchmark's JSON file: the machine and software, the settings it ran with, then its rows."""
    report = {"machine": machine(), "software": software.versions(), **settings, "rows": rows}
    with atomic_path(path) as temporary:
        temporary.write_text(json.dumps(report, indent=2))


def write_json(rows: list[Row], path: str, seconds: float, steal: float) -> None:
    write_report(
        path,
        [dataclasses.asdict(r) for r in rows],
        seconds_per_config=seconds,
        repeats=REPEATS,
        cpu_steal_fraction=steal,
        mujoco_gl=os.environ.get("MUJOCO_GL"),
    )
