"""``kpbench train``: PPO (rsl-rl's ``OnPolicyRunner``, unchanged) on a kpbench task.

A run's folder holds:
- ``config.json``: the fully resolved config (baselines/ppo.toml + the task's file + overrides);
- ``rsl_rl/``: rsl-rl's TensorBoard logs and checkpoints (``model_<it>.pt``), with our evaluation
  returns beside them (``Eval/mean_return``), and ``console.log`` (rsl-rl's per-iteration printout);
- ``returns.csv``: env steps, mean training-episode return, mean and std evaluation return;
- ``checkpoint.pt``: models, optimizer, evaluations so far and the run it is (config, seed, steps),
  read back with ``weights_only=True``: an interrupted run resumes from it (its episodes restart),
  a folder holding another run is refused (``kpbench.rl.runfolder``);
- ``policy.onnx``: the final actor with its observation normalizer (``kpbench evaluate`` runs it);
- ``policy-300k.onnx``: the actor at each leaderboard budget the run passes on its way (a 1M run's
  at 300k), so that its entry at that budget can be verified too (``result.json``'s ``policies_at``);
- ``result.json``, written last: the run's summary. A folder with it is a finished run.

Evaluation: every ``evaluation.every_steps`` env steps and at the end, ``evaluation.episodes``
episodes with deterministic actions, seeded from ``EVALUATION_SEED`` (disjoint from the seeds of
the training envs, ``TRAINING_SEED_STRIDE * seed + i``). A run on a ``textured`` task is also
evaluated at the end on its ``textured-heldout`` twin, whose backgrounds it never saw
(``result.json``'s ``heldout``: the generalization track).
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import sys
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from kpbench import registry, software, timing
from kpbench.errors import KpbenchError
from kpbench.evaluation import EVALUATION_SEED, MAX_TRAINING_SEED, TRAINING_SEED_STRIDE, run_episodes, summary
from kpbench.fileio import atomic_path, file_sha256, load_torch_state, room_checked, write_json_atomic
from kpbench.rl import config as configs
from kpbench.rl import runfolder
from kpbench.rl.policy import export_onnx
from kpbench.rl.runfolder import CHECKPOINT, CONFIG, KEPT_POLICIES, POLICY, RESULT, RunRecord
from kpbench.rl.timed_update import TimedUpdate
from kpbench.rl.vecenv import OBSERVATION_GROUP, RslRlVecEnv, observation_group
from kpbench.vector import make_vec
from kpbench.version import __version__

RESULT_SCHEMA = 1
UNTIMED = {"seconds": 0.0, "update_seconds": 0.0, "parts": 0}  # a checkpoint's timing before any sitting


class Interrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C, with what its folder kept: the checkpoint's step, or None."""

    def __init__(self, folder: Path, kept_steps: int | None, env_steps: int) -> None:
        super().__init__(folder, kept_steps, env_steps)
        self.folder, self.kept_steps, self.env_steps = folder, kept_steps, env_steps

    def kept(self) -> str:
        """What was kept, in words."""
        if self.kept_steps is None:
            return "nothing kept (no update had finished)"
        return f"kept {self.folder / CHECKPOINT} at step {self.kept_steps:,} of {self.env_steps:,}"


def _say(line: str) -> None:
    print(f"kpbench train: {line}", file=sys.stderr)


def _actor_policy(actor, frame_downsample: int):
    def act(observations: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return actor({OBSERVATION_GROUP: observation_group(observations, frame_downsample)}).numpy()

    return act


def train(
    task_id: str,
    steps: int,
    seed: int,
    out: str | os.PathLike,
    config_file: str | os.PathLike | None = None,
    overrides: dict[str, Any] | None = None,
    progress: bool = True,
    restart: bool = False,
    log: Callable[[str], None] = _say,
) -> dict[str, Any]:
    """Trains PPO on ``task_id`` for ``steps`` env steps (rounded up to whole updates, which ``log``
    says) into ``out``; returns the run's result (also written to ``out/result.json``).

    A folder holding this run resumes (or, finished at a shorter budget, trains on; finished,
    returns its result); one holding another run raises ``RunMismatchError``, unless ``restart``
    discards it first (``kpbench.rl.runfolder``). Ctrl-C raises ``Interrupted``, which says what
    the folder kept."""
    if not isinstance(seed, int) or not 0 <= seed <= MAX_TRAINING_SEED:
        raise KpbenchError(f"seed {seed} is outside 0..{MAX_TRAINING_SEED}; evaluation seeds start above it")
    if not isinstance(steps, int) or steps <= 0:
        raise KpbenchError(f"--steps must be a positive whole number, got {steps}")
    config = configs.prepare(task_id, config_file, overrides)
    out = Path(out)
    per_update = configs.steps_per_update(config)
    iterations, env_steps = runfolder.budget(config, steps)
    if env_steps != steps:
        log(
            f"--steps {steps:,} rounded up to {env_steps:,}: whole PPO updates of {per_update:,} env steps "
            f"(env.num_envs {config['env']['num_envs']} x runner.num_steps_per_env "
            f"{config['runner']['num_steps_per_env']})"
        )
    wanted = RunRecord(config, seed, env_steps)
    if restart and _holds_anything(out):
        runfolder.discard(out)
        log(f"--restart: discarded the run {out} held; training from scratch")
    action, there = runfolder.plan(out, wanted)
    if action == "finished":
        log(f"{out} already holds this run, finished ({env_steps:,} steps): nothing to do (--restart trains it again)")
        return json.loads((out / RESULT).read_text())
    if action == "extend":
        _reopen(out, there.run.env_steps, log, env_steps)
    out.mkdir(parents=True, exist_ok=True)
    try:
        # a full disk or a file-size limit anywhere in the run (rsl-rl's logs and checkpoints
        # included) is one line naming the folder; what was written before stays resumable
        with room_checked(out, needed=lambda: 2 * _folder_bytes(out) + RUN_HEADROOM):
            return _train(config, steps, seed, out, iterations, progress, log)
    except KeyboardInterrupt:
        kept = None
        if (out / CHECKPOINT).is_file():
            kept = int(load_torch_state(out / CHECKPOINT, KpbenchError)["iterations"]) * per_update
        raise Interrupted(out, kept, env_steps) from None


RUN_HEADROOM = 16 << 20  # a short run's logs, checkpoints and policies: a few MB


def _folder_bytes(folder: Path) -> int:
    """The bytes of the files under ``folder`` (0 where it cannot be read)."""
    try:
        return sum(f.stat().st_size for f in folder.rglob("*") if f.is_file())
    except OSError:
        return 0


def _holds_anything(out: Path) -> bool:
    return any((out / name).exists() for name in (RESULT, CHECKPOINT, CONFIG, "rsl_rl"))


def _reopen(out: Path, finished_steps: int, log: Callable[[str], None], env_steps: int) -> None:
    """Makes a run finished at ``finished_steps`` an unfinished one again, to train on: its result
    goes (it is written anew at the end), its final policy stays as the policy at that budget
    where it is a leaderboard budget, as a run passing it keeps it."""
    if finished_steps in KEPT_POLICIES and (out / POLICY).is_file():
        shutil.copyfile(out / POLICY, out / KEPT_POLICIES[finished_steps])
    (out / RESULT).unlink()
    log(f"extending the finished {finished_steps:,}-step run in {out} to {env_steps:,} steps")


def _train(
    config: dict[str, Any],
    steps: int,
    seed: int,
    out: Path,
    iterations: int,
    progress: bool,
    log: Callable[[str], None],
) -> dict[str, Any]:
    """The training itself, into a folder that holds this run or nothing."""
    from rsl_rl.runners import OnPolicyRunner

    per_update = configs.steps_per_update(config)
    every = max(1, round(config["evaluation"]["every_steps"] / per_update))
    record = runfolder.record_json(config, seed, steps)
    write_json_atomic(
        out / CONFIG,
        {**config, "steps": steps, "seed": seed, "iterations": iterations, "env_steps": iterations * per_update},
    )

    torch.manual_seed(seed)
    np.random.seed(seed)
    options = configs.env_options(config)
    frame_downsample = configs.frame_downsample(config)
    env = RslRlVecEnv(
        config["task"],
        config["env"]["num_envs"],
        TRAINING_SEED_STRIDE * seed,
        config["env"]["vectorization"],
        frame_downsample=frame_downsample,
        **options,
    )
    evaluation_envs = make_vec(
        config["task"], config["evaluation"]["episodes"], config["env"]["vectorization"], **options
    )
    log_dir = out / "rsl_rl"
    log_dir.mkdir(exist_ok=True)
    with open(log_dir / "console.log", "a") as console, contextlib.redirect_stdout(console):  # its model printout
        runner = OnPolicyRunner(env, configs.runner_config(config), str(log_dir), device="cpu")
    update = TimedUpdate.around(runner, config)
    state = _resume(out / CHECKPOINT, runner)
    if state["iterations"]:
        log(f"resuming {out / CHECKPOINT} at step {state['iterations'] * per_update:,} of {iterations * per_update:,}")
    done = state["iterations"]

    recent: deque[float] = deque(maxlen=20)
    since_evaluation: list[float] = []
    bar = tqdm(
        total=iterations * per_update, initial=done * per_update, unit="step", desc=config["task"], disable=not progress
    )

    def on_step(returns: np.ndarray) -> None:
        bar.update(env.num_envs)
        recent.extend(returns.tolist())
        since_evaluation.extend(returns.tolist())

    env.listeners.append(on_step)
    began = time.perf_counter()
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(log_dir))
    try:
        while done < iterations:
            chunk = min(every, iterations - done)
            with open(log_dir / "console.log", "a") as console, contextlib.redirect_stdout(console):
                runner.learn(chunk)
            runner.current_learning_iteration += 1  # learn() leaves it on its last iteration
            done += chunk
            policy = _actor_policy(runner.get_inference_policy(), frame_downsample)
            returns = run_episodes(evaluation_envs, policy, EVALUATION_SEED)
            evaluation = {"env_steps": done * per_update, **summary(returns)}
            evaluation["train_return"] = float(np.mean(since_evaluation)) if since_evaluation else None
            since_evaluation.clear()
            state["evaluations"].append(evaluation)
            if evaluation["env_steps"] in KEPT_POLICIES and done < iterations:
                _export(runner, out / KEPT_POLICIES[evaluation["env_steps"]], env, seed, evaluation["env_steps"])
            writer.add_scalar("Eval/mean_return", evaluation["mean"], evaluation["env_steps"])
            writer.flush()
            timed = {
                "seconds": state["seconds"] + time.perf_counter() - began,
                "update_seconds": state["update_seconds"] + update.seconds,
                "timed_from": state["timed_from"],
                "parts": state["parts"] + 1,
            }
            _save_checkpoint(out / CHECKPOINT, runner, done, state["evaluations"], {**timed, "run_json": record})
            _write_csv(out / "returns.csv", state["evaluations"])
            elapsed = time.perf_counter() - began
            bar.set_postfix(
                eval=f"{evaluation['mean']:.0f}",
                train=f"{np.mean(recent):.0f}" if recent else "-",
                sps=f"{(done - state['iterations']) * per_update / elapsed:.0f}",
            )
    finally:
        update.restore()
        bar.close()
        writer.close()
        env.close()
        evaluation_envs.close()
    # a resumed run's timing covers every part of it (what its checkpoint recorded, then this one)
    seconds = state["seconds"] + time.perf_counter() - began
    update_seconds = state["update_seconds"] + update.seconds
    trained_steps = (done - state["timed_from"]) * per_update
    policy_path = _export(runner, out / POLICY, env, seed, done * per_update)
    policies_at = [
        {"env_steps": steps, "policy": name, "policy_sha256": file_sha256(out / name)}
        for steps, name in sorted(KEPT_POLICIES.items())
        if steps < done * per_update and (out / name).is_file()
    ]
    heldout = _heldout_evaluation(env.task_spec, runner, config, options, frame_downsample)
    result = {
        "schema": RESULT_SCHEMA,
        "task": env.task_spec.describe(),
        "seed": seed,
        "steps": steps,  # as asked; env_steps: rounded up to whole updates
        "env_steps": done * per_update,
        "final": state["evaluations"][-1],
        "evaluations": state["evaluations"],
        **({"heldout": heldout} if heldout else {}),
        "policy": POLICY,
        "policy_sha256": file_sha256(policy_path),
        **({"policies_at": policies_at} if policies_at else {}),
        "timing": {
            "seconds": round(seconds, 3),
            "env_steps_per_second": round(trained_steps / seconds, 1) if trained_steps else None,
            "update_seconds": round(update_seconds, 3),
            "rollout_and_evaluation_seconds": round(seconds - update_seconds, 3),
            "parts": state["parts"] + 1,  # how many sittings the timing covers (1: never resumed)
        },
        "config": config,
        "kpbench": __version__,
        "software": software.versions(),
        "machine": timing.machine(),
    }
    write_json_atomic(out / RESULT, result)
    return result


def _export(runner, path: Path, env: RslRlVecEnv, seed: int, env_steps: int) -> Path:
    metadata = {
        "task": env.task_spec.describe(),
        "seed": seed,
        "env_steps": env_steps,
        "kpbench": __version__,
        "software": software.versions(),
    }
    frames = (env.envs.single_observation_space.shape, env.frame_downsample)
    return export_onnx(runner.alg.get_policy(), path, metadata, frames=frames)


def _heldout_evaluation(task, runner, config: dict, options: dict, frame_downsample: int) -> dict[str, Any] | None:
    """For a run on a ``textured`` task, the final policy's evaluation on its ``textured-heldout``
    twin (the generalization track), as the evaluations during training are made."""
    twin = registry.heldout_twin(task)
    if twin is None:
        return None
    envs = make_vec(twin.id, config["evaluation"]["episodes"], config["env"]["vectorization"], **options)
    try:
        policy = _actor_policy(runner.get_inference_policy(), frame_downsample)
        return {"task": twin.id, **summary(run_episodes(envs, policy, EVALUATION_SEED))}
    finally:
        envs.close()


def _save_checkpoint(path: Path, runner, iterations: int, evaluations: list[dict], extra: dict[str, Any]) -> None:
    """``extra``: the timing so far and ``run_json``, the run it is (``kpbench.rl.runfolder``)."""
    state = {**runner.alg.save(), "iterations": iterations, "evaluations_json": json.dumps(evaluations), **extra}
    with atomic_path(path) as temporary:
        torch.save(state, temporary)


def _resume(path: Path, runner) -> dict[str, Any]:
    """Loads our own checkpoint (never rsl-rl's ``load``, which unpickles with weights_only=False)."""
    if not path.exists():
        return {"iterations": 0, "evaluations": [], **UNTIMED, "timed_from": 0}
    state = load_torch_state(path, KpbenchError)
    runner.alg.load(state, None, strict=True)
    iterations = int(state["iterations"])
    runner.current_learning_iteration = iterations
    # a checkpoint written before timings were kept: the timing starts at this sitting
    timed = {key: state.get(key, default) for key, default in {**UNTIMED, "timed_from": iterations}.items()}
    return {"iterations": iterations, "evaluations": json.loads(state["evaluations_json"]), **timed}


def _write_csv(path: Path, evaluations: list[dict]) -> None:
    with atomic_path(path) as temporary, open(temporary, "w", newline="") as handle:
        rows = csv.writer(handle)
        rows.writerow(["env_steps", "train_return", "eval_return_mean", "eval_return_std"])
        for e in evaluations:
            train_return = "" if e["train_return"] is None else f"{e['train_return']:.2f}"
            rows.writerow([e["env_steps"], train_return, f"{e['mean']:.2f}", f"{e['std']:.2f}"])
