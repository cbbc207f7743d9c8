"""``kpbench sweep``: many independent training runs, in a local process pool or on a Ray cluster.

Layout: ``out/<task id>/seed<S>/``, each a ``kpbench train`` folder. Before any run starts, every
folder is compared with the run asked for (``kpbench.rl.runfolder``: config, seed and budget): a
folder finished at this budget is skipped, so an interrupted sweep resumes where it stopped; one
holding another run (another config, a longer run, or a shorter finished one without the checkpoint
to go on from) stops the sweep with one line naming the folder and both runs, unless ``restart``,
which discards those folders and trains them from scratch.

On Ray each run is one Ray task. It trains in a scratch folder of the node it lands on and
returns the run's small files (result, config, curve, ONNX policy); the driver writes them into
the layout, result.json last, so a cluster needs no shared filesystem.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kpbench import registry
from kpbench.errors import KpbenchError
from kpbench.fileio import atomic_path
from kpbench.rl import config as configs
from kpbench.rl import runfolder
from kpbench.rl.runfolder import CONFIG, POLICY, RESULT, RunMismatchError, RunRecord

# What a Ray task sends back; TensorBoard logs and checkpoints stay on the node.
RETURNED_FILES = (CONFIG, "returns.csv", POLICY, RESULT)


@dataclass(frozen=True)
class Run:
    task: str  # canonical versioned id
    seed: int

    def folder(self, out: Path) -> Path:
        """Where this run lives under ``out``: ``out/<task>/seed<S>``."""
        return out / self.task / f"seed{self.seed}"


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` -> [0, 1, 2, 3, 4]; ``"0,3,7"`` and mixes like ``"0-2,9"`` too."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            low, _, high = part.strip().partition("-")
            seeds.extend(range(int(low), int(high or low) + 1))
    except ValueError:
        raise KpbenchError(f"--seeds {text!r}: expected a range like 0-4 or a list like 0,3,7") from None
    if not seeds:
        raise KpbenchError(f"--seeds {text!r}: no seeds")
    return sorted(set(seeds))


@dataclass(frozen=True)
class Plan:
    todo: list[Run]  # in order, seed by seed
    finished: list[Run]
    discard: list[Run]  # of todo: folders holding another run, to discard first (restart)


def plan(
    tasks: Iterable[str],
    seeds: Iterable[int],
    out: Path,
    steps: int,
    config_file: str | os.PathLike | None = None,
    overrides: dict[str, Any] | None = None,
    restart: bool = False,
) -> Plan:
    """All runs of the sweep, each folder checked against its run; seed by seed, so that a sweep
    stopped halfway has the same number of seeds of every task. A folder holding another run
    raises ``RunMismatchError`` (naming it, both runs, and how many more there are) unless
    ``restart``; the configs are checked (``config.prepare``) before anything else."""
    if steps <= 0:
        raise KpbenchError(f"--steps must be positive, got {steps}")
    tasks = [registry.spec(task).id for task in tasks]
    wanted = {}
    for task in tasks:
        config = configs.prepare(task, config_file, overrides)
        wanted[task] = runfolder.budget(config, steps)[1], config
    todo, finished, discard, refused = [], [], [], []
    for run in (Run(task, seed) for seed in seeds for task in tasks):
        env_steps, config = wanted[run.task]
        try:
            action, _ = runfolder.plan(run.folder(out), RunRecord(config, run.seed, env_steps))
        except RunMismatchError as error:
            if not restart:
                refused.append(error)
                continue
            action = "discard"
            discard.append(run)
        (finished if action == "finished" else todo).append(run)
    if refused:
        more = f" (and {len(refused) - 1} more folder(s) like it)" if len(refused) > 1 else ""
        raise RunMismatchError(f"{refused[0]}{more}")
    return Plan(todo, finished, discard)


def _train_one(run: Run, steps: int, folder: str, config_file: str | None, overrides: dict) -> dict:
    from kpbench.rl.train import train  # torch threads: the config's [threads]

    return train(run.task, steps, run.seed, folder, config_file, overrides, progress=False)


def _exit_on_sigterm(signum, frame) -> None:
    raise SystemExit(128 + signum)


def _train_on_ray_node(run: Run, steps: int, config_file: str | None, overrides: dict) -> dict[str, bytes]:
    with tempfile.TemporaryDirectory(prefix="kpbench-run-") as scratch:
        _train_one(run, steps, scratch, config_file, overrides)
        kept = sorted(path.name for path in Path(scratch).glob("policy-*.onnx"))  # policies at shorter budgets
        return {name: (Path(scratch) / name).read_bytes() for name in (*kept, *RETURNED_FILES)}


def _write_run(folder: Path, files: dict[str, bytes]) -> None:
    for name in sorted(files, key=lambda name: name == RESULT):  # result.json last: it marks the run finished
        with atomic_path(folder / name) as temporary:
            temporary.write_bytes(files[name])


def sweep(
    tasks: list[str],
    seeds: list[int],
    steps: int,
    out: str | os.PathLike,
    workers: int = 1,
    ray_address: str | None = None,
    config_file: str | None = None,
    overrides: dict[str, Any] | None = None,
    log=print,
    restart: bool = False,
) -> list[Run]:
    """Runs every (task, seed) not finished yet (see ``plan``); returns the runs this call trained."""
    out = Path(out)
    if workers < 1:
        raise KpbenchError(f"--workers must be at least 1, got {workers}")
    planned = plan(tasks, seeds, out, steps, config_file, overrides, restart)
    todo = planned.todo
    for run in planned.discard:
        runfolder.discard(run.folder(out))
    discarded = f", {len(planned.discard)} folder(s) of other runs discarded" if planned.discard else ""
    log(f"sweep: {len(todo)} run(s) to do, {len(planned.finished)} already finished in {out}{discarded}")
    if not todo:
        return []
    overrides = overrides or {}
    if ray_address is not None:
        _sweep_on_ray(todo, steps, out, ray_address, config_file, overrides, log)
        return todo
    # spawn: no inherited GL contexts or torch threads. Not multiprocessing.Pool: its workers are
    # daemons, which may not start the async env workers a learned-kp run needs.
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = {
            pool.submit(_train_one, run, steps, str(run.folder(out)), config_file, overrides): run for run in todo
        }
        previous = signal.signal(signal.SIGTERM, _exit_on_sigterm)
        try:
            for future in concurrent.futures.as_completed(futures):
                run, result = futures[future], future.result()
                log(f"done {run.task} seed {run.seed}: return {result['final']['mean']:.1f} -> {run.folder(out)}")
        except BaseException:
            # A SIGTERM (or an error) ends the runs in flight too; each resumes from its checkpoint.
            for process in list(getattr(pool, "_processes", {}).values()):
                process.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        finally:
            signal.signal(signal.SIGTERM, previous)
    return todo


def _sweep_on_ray(todo: list[Run], steps: int, out: Path, address: str, config_file, overrides, log) -> None:
    try:
        import ray
    except ModuleNotFoundError:
        raise KpbenchError("--ray needs Ray: pip install 'kpbench[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:  # "local" starts a private instance on this machine; else connect to the cluster
        ray.init(address=None if address == "local" else address, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(_train_on_ray_node)
        pending = {remote.remote(run, steps, config_file, overrides): run for run in todo}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            run = pending.pop(ready[0])
            _write_run(run.folder(out), ray.get(ready[0]))
            log(f"done {run.task} seed {run.seed} (ray) -> {run.folder(out)}")
    finally:
        if started_here:
            ray.shutdown()
