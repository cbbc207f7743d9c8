"""``kpbench train-bench``: PPO training env steps/s per task (the reference config), split into
rollout (env steps + policy actions) and update (PPO epochs) time, beside the same vector env
stepped with random actions in the same run."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import time

import torch
from tqdm import tqdm

from kpbench import bench
from kpbench.rl import config as configs
from kpbench.rl.train import _Timed
from kpbench.rl.vecenv import RslRlVecEnv


@dataclasses.dataclass
class Row:
    task: str
    vectorization: str
    num_envs: int
    train_steps_per_s: float
    rollout_s_per_update: float
    update_s_per_update: float
    env_only_steps_per_s: float

    @property
    def vs_env_only(self) -> float:
        return self.train_steps_per_s / self.env_only_steps_per_s


def measure(task_id: str, iterations: int) -> Row:
    from rsl_rl.runners import OnPolicyRunner

    config = configs.resolve(task_id)
    per_update = configs.steps_per_update(config)
    env = RslRlVecEnv(config["task"], config["env"]["num_envs"], 0, config["env"]["vectorization"])
    runner = OnPolicyRunner(env, configs.runner_config(config), None, device="cpu")
    update = runner.alg.update = _Timed(runner.alg.update)
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            runner.learn(1)  # warm-up: first calls allocate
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
        iterations * per_update / seconds,
        (seconds - update.seconds) / iterations,
        update.seconds / iterations,
        env_only,
    )


def run(tasks: list[str], iterations: int) -> list[Row]:
    return [measure(task, iterations) for task in tqdm(tasks, desc="train-bench", unit="task")]


def table(rows: list[Row]) -> str:
    header = (
        f"{'task':24} {'envs':>10} {'train steps/s':>13} {'rollout s':>9} {'update s':>8} {'env only':>9} {'ratio':>6}"
    )
    lines = [header, "-" * len(header)]
    for r in rows:
        lines.append(
            f"{r.task:24} {f'{r.vectorization} x{r.num_envs}':>10} {r.train_steps_per_s:13.0f} "
            f"{r.rollout_s_per_update:9.2f} {r.update_s_per_update:8.2f} {r.env_only_steps_per_s:9.0f} "
            f"{r.vs_env_only:6.2f}"
        )
    lines.append("rollout/update: seconds per PPO update of 4,000 env steps; ratio = training / env alone")
    return "\n".join(lines)


def write_json(rows: list[Row], path: str, iterations: int) -> None:
    bench.write_report(
        path,
        [{**dataclasses.asdict(r), "vs_env_only": r.vs_env_only} for r in rows],
        torch_threads=torch.get_num_threads(),
        iterations=iterations,
    )
