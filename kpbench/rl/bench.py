"""``kpbench bench train``: PPO training env steps/s per task (the reference config), split into
rollout (env steps + policy actions) and update (PPO epochs) time, beside the same vector env
stepped with random actions in the same run; on an idle machine and with another process holding
one core, for each torch thread count of the update (how the config's ``threads`` were chosen)."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import time

from tqdm import tqdm

from kpbench import timing
from kpbench.rl import config as configs

LOADS, load = timing.LOADS, timing.load  # shared with ``kpbench bench env --targets``


@dataclasses.dataclass
class Row:
    """One case: training and env-only steps/s, and the seconds per update spent in each part."""

    task: str
    vectorization: str
    num_envs: int
    load: str  # one of LOADS
    update_threads: int
    train_steps_per_s: float
    rollout_s_per_update: float
    update_s_per_update: float
    env_only_steps_per_s: float

    @property
    def vs_env_only(self) -> float:
        """Training steps/s as a fraction of the env-only steps/s: the share the update leaves."""
        return self.train_steps_per_s / self.env_only_steps_per_s


def measure(task_id: str, iterations: int, update_threads: int, load_name: str = "idle") -> Row:
    """Trains ``iterations`` PPO updates of the reference config with ``update_threads`` torch
    threads in the update, under ``load_name``; then steps the same vector env alone."""
    import torch
    from rsl_rl.runners import OnPolicyRunner

    from kpbench.rl.timed_update import TimedUpdate
    from kpbench.rl.vecenv import RslRlVecEnv

    config = configs.override(configs.resolve(task_id), {"threads": {"update": update_threads}})
    per_update = configs.steps_per_update(config)
    env = RslRlVecEnv(config["task"], config["env"]["num_envs"], 0, config["env"]["vectorization"])
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints its models
        runner = OnPolicyRunner(env, configs.runner_config(config), None, device="cpu")
    update = TimedUpdate.around(runner, config)
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            runner.learn(1)  # warm-up: first calls allocate
        with load(load_name), contextlib.redirect_stdout(io.StringIO()):
            update.seconds = 0.0
            start = time.perf_counter()
            runner.learn(iterations)
            seconds = time.perf_counter() - start
            actions = torch.rand(env.num_envs, env.num_actions) * 2 - 1
            steps = config["runner"]["num_steps_per_env"]
            start = time.perf_counter()
            for _ in range(steps):
                env.step(actions)
            env_only = steps * env.num_envs / (time.perf_counter() - start)
    finally:
        update.restore()
        env.close()
    return Row(
        config["task"],
        config["env"]["vectorization"],
        env.num_envs,
        load_name,
        update_threads,
        iterations * per_update / seconds,
        (seconds - update.seconds) / iterations,
        update.seconds / iterations,
        env_only,
    )


def run(tasks: list[str], iterations: int, threads: list[int], loads: list[str]) -> list[Row]:
    """A row per task, load and update thread count (``measure``)."""
    cases = [(task, name, t) for task in tasks for name in loads for t in threads]
    return [measure(task, iterations, t, name) for task, name, t in tqdm(cases, desc="train-bench", unit="case")]


def table(rows: list[Row]) -> str:
    """The rows as a fixed-width text table, with a line that explains the columns."""
    header = (
        f"{'task':24} {'envs':>10} {'load':>12} {'threads':>7} {'train steps/s':>13} {'rollout s':>9} "
        f"{'update s':>8} {'env only':>9} {'ratio':>6}"
    )
    lines = [header, "-" * len(header)]
    for r in rows:
        lines.append(
            f"{r.task:24} {f'{r.vectorization} x{r.num_envs}':>10} {r.load:>12} {r.update_threads:7d} "
            f"{r.train_steps_per_s:13.0f} {r.rollout_s_per_update:9.2f} {r.update_s_per_update:8.2f} "
            f"{r.env_only_steps_per_s:9.0f} {r.vs_env_only:6.2f}"
        )
    lines.append(
        "threads: torch threads in PPO's update (the rollout keeps one); rollout/update: seconds per PPO update "
        "of 4,000 env steps; ratio = training / env alone under the same load"
    )
    return "\n".join(lines)


def write_json(rows: list[Row], path: str, iterations: int) -> None:
    """Writes the rows of ``run`` as the bench's JSON report (``timing.write_report``)."""
    timing.write_report(
        path,
        [{**dataclasses.asdict(r), "vs_env_only": r.vs_env_only} for r in rows],
        iterations=iterations,
    )
