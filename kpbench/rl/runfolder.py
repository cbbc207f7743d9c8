"""What a run folder holds, and whether it is the run that ``kpbench train`` or ``kpbench sweep``
was asked for: a folder is resumed, extended or skipped only when it holds that very run, never
another one (its weights would be written out under the new run's name).

A run is its resolved config (which names the task and its [env] options), its seed and its
budget: the env steps it trains, ``--steps`` rounded up to whole PPO updates. A folder says which
run it holds in ``result.json`` (a finished run), else in ``checkpoint.pt`` (an interrupted one),
else in ``config.json`` (a run stopped before its first checkpoint). A checkpoint written before
checkpoints recorded their run is read with the ``config.json`` beside it.

Budgets: a longer budget for the same run resumes it and trains on (a finished run is extended).
This is sound because no update depends on the budget: the learning rate is fixed or follows the
KL (rsl-rl's adaptive schedule), never the number of updates left. What differs from a run
trained in one sitting is what differs for every resumed run: the envs' episodes restart and the
random generators are seeded anew at each sitting (``timing.parts`` in the result counts them),
and where the shorter budget was not a multiple of ``evaluation.every_steps`` the later
evaluations fall that far off the grid. A budget below what a folder already trained is another
run, and refused.
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kpbench.errors import KpbenchError
from kpbench.fileio import load_torch_state
from kpbench.rl import config as configs
from kpbench.spec import BUDGETS

RESULT, POLICY, CHECKPOINT, CONFIG = "result.json", "policy.onnx", "checkpoint.pt", "config.json"
# env steps -> the file in which a longer run keeps its policy there: policy-300k.onnx
KEPT_POLICIES = {steps: f"policy-{name}.onnx" for name, steps in BUDGETS.items()}
# what config.json holds beside the config
RUN_KEYS = ("steps", "seed", "iterations", "env_steps")
# config values that change how a run is computed, not what it computes: resuming with others is
# the same run (where the config file was read, torch threads, sync or async envs, rsl-rl's own
# checkpoint interval)
NOT_THE_RUN = ("source", "threads", "env.vectorization", "runner.save_interval")
RESTART = "train into another --out, or pass --restart to discard it and start over"


class RunMismatchError(KpbenchError):
    """A run folder that holds another run than the one asked for."""


@dataclass(frozen=True)
class RunRecord:
    """A run: its resolved config, seed and budget (env steps: whole updates)."""

    config: dict[str, Any]
    seed: int
    env_steps: int

    @property
    def name(self) -> str:
        """The task id, with ``-confidence`` where the [env] options add the confidences."""
        return configs.run_name({"id": self.config["task"], **configs.env_options(self.config)})

    def identity(self) -> dict[str, Any]:
        """What makes this run this run, budget aside: the seed and every config value (dotted
        keys) but those in ``NOT_THE_RUN``."""
        values = {key: value for key, value in _flat(self.config).items() if not _excluded(key)}
        return {"seed": self.seed, **values}

    def describe(self, keys: Iterable[str] = ()) -> str:
        """``walker-joints-v0 seed 9``, with the values of (the first three of) ``keys``: the
        config values that tell it apart from another run."""
        values = self.identity()
        shown = [f"{key}={json.dumps(values.get(key))}" for key in keys if key not in ("seed", "task")]
        if len(shown) > 3:
            shown = [*shown[:3], f"and {len(shown) - 3} more"]
        return f"{self.name} seed {self.seed}" + (f" ({', '.join(shown)})" if shown else "")


@dataclass(frozen=True)
class Held:
    """The run a folder holds: ``run.env_steps`` is how far it trained (a finished run: all of it)."""

    run: RunRecord
    finished: bool
    has_checkpoint: bool
    told_by: str  # the file that says which run it is


def record_json(config: dict[str, Any], seed: int, steps: int) -> str:
    """What a checkpoint records of its run (``run_json``)."""
    return json.dumps({"config": config, "seed": seed, "steps": steps})


def held(folder: Path) -> Held | None:
    """The run ``folder`` holds, or None if it holds none."""
    try:
        return _held(folder)
    except (KeyError, TypeError, ValueError) as error:  # a record without its config, seed or steps
        raise RunMismatchError(f"{folder}: its run record lacks or garbles {error}; {RESTART}") from None


def _held(folder: Path) -> Held | None:
    has_checkpoint = (folder / CHECKPOINT).is_file()
    if (folder / RESULT).is_file():
        result = _read_json(folder / RESULT)
        run = RunRecord(result["config"], int(result["seed"]), int(result["env_steps"]))
        return Held(run, True, has_checkpoint, RESULT)
    if has_checkpoint:
        state = load_torch_state(folder / CHECKPOINT, KpbenchError)
        if "run_json" in state:
            recorded, told_by = json.loads(state["run_json"]), CHECKPOINT
        elif (folder / CONFIG).is_file():  # a checkpoint from before checkpoints recorded their run
            recorded, told_by = _config_json(folder), CONFIG
        else:
            raise RunMismatchError(
                f"{folder / CHECKPOINT} does not say which run it is (no {CONFIG} beside it); {RESTART}"
            )
        steps = int(state["iterations"]) * configs.steps_per_update(recorded["config"])
        return Held(RunRecord(recorded["config"], int(recorded["seed"]), steps), False, True, told_by)
    if (folder / CONFIG).is_file():
        recorded = _config_json(folder)
        return Held(RunRecord(recorded["config"], int(recorded["seed"]), 0), False, False, CONFIG)
    return None


def plan(folder: Path, wanted: RunRecord) -> tuple[str, Held | None]:
    """What to do with ``folder`` to get ``wanted``: ``new`` (nothing there, or only the config of
    this run), ``resume`` (this run, interrupted), ``extend`` (this run, finished at a shorter
    budget) or ``finished`` (this run, done). Another run, a longer one, or a finished shorter one
    without the checkpoint to go on from raise a one-line ``RunMismatchError`` naming both."""
    there = held(folder)
    if there is None:
        return "new", None
    own, asked = there.run.identity(), wanted.identity()
    differing = sorted(key for key in own.keys() | asked.keys() if own.get(key, None) != asked.get(key, None))
    state = f"finished at {there.run.env_steps:,} steps" if there.finished else f"at step {there.run.env_steps:,}"
    if differing:
        raise RunMismatchError(
            f"{folder} holds {there.run.describe(differing)}, {state} ({there.told_by}), not the run asked for: "
            f"{wanted.describe(differing)}; {RESTART}"
        )
    if there.run.env_steps > wanted.env_steps:
        raise RunMismatchError(
            f"{folder} holds {wanted.describe()} {state}, past the {wanted.env_steps:,} steps asked for; ask for "
            f"--steps {there.run.env_steps} or more, or pass --restart to discard it and start over"
        )
    if there.finished and there.run.env_steps == wanted.env_steps:
        return "finished", there
    if there.finished and not there.has_checkpoint:
        raise RunMismatchError(
            f"{folder} holds {wanted.describe()} {state} and no {CHECKPOINT} to train on to the {wanted.env_steps:,} "
            f"steps asked for; {RESTART}"
        )
    return ("extend" if there.finished else "resume" if there.has_checkpoint else "new"), there


def discard(folder: Path) -> None:
    """Removes what ``kpbench train`` writes into ``folder`` (and nothing else of it)."""
    for name in (RESULT, CHECKPOINT, POLICY, CONFIG, "returns.csv", *KEPT_POLICIES.values()):
        (folder / name).unlink(missing_ok=True)
    shutil.rmtree(folder / "rsl_rl", ignore_errors=True)


def budget(config: dict[str, Any], steps: int) -> tuple[int, int]:
    """``--steps`` as whole PPO updates: (updates, env steps)."""
    per_update = configs.steps_per_update(config)
    iterations = math.ceil(steps / per_update)
    return iterations, iterations * per_update


def _flat(node: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in node.items():
        if isinstance(value, dict) and value:
            flat.update(_flat(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _excluded(key: str) -> bool:
    return any(key == name or key.startswith(f"{name}.") for name in NOT_THE_RUN)


def _read_json(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise RunMismatchError(f"{path}: not a readable run record ({error}); {RESTART}") from None


def _config_json(folder: Path) -> dict[str, Any]:
    data = _read_json(folder / CONFIG)
    return {"config": {k: v for k, v in data.items() if k not in RUN_KEYS}, "seed": data.get("seed")}
