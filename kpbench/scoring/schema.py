"""The leaderboard's submission format (schema version 1) and its validation.

A submission is one JSON file (``leaderboard/submissions/*.json``; a full example is
``leaderboard/example_submission.json``)::

    {"schema_version": 1, "method": "...", "authors": ["..."], "code_url": "https://...",
     "description": "...",
     "software": {"mujoco": "4.0.1", "dm_control": "1.0.52", ...},  (optional)
     "results": {
        "walker-learned-kp-v2": {
           "env_steps": 1000000,
           "seeds": [{"seed": 0, "return": 702.4,
                      "policy": "policies/walker-0.onnx",           (optional, relative to the file)
                      "curve": [[100000, 210.0], [200000, 350.2]]}, (optional)
                     ...]},
        "walker-learned-kp-textured-heldout-v2": {"trained_on": "walker-learned-kp-textured-v2", ...}}}

``software`` (optional, recommended): the versions the results were made with, as
``kpbench.software.versions()`` gives them; the board shows each entry's MuJoCo and dm_control and
warns where they differ from the reference entries' (a MuJoCo release can change the dynamics).

``return``: the mean evaluation return of that training seed (dm_control scale, 0-1000). Results on
``*-textured-heldout`` ids form the generalization track and must say ``trained_on`` the
``*-textured`` twin. ``validate`` reports every problem at once, each naming the file and field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from kpbench import registry
from kpbench.errors import UnknownTaskError

SCHEMA_VERSION = 1
MIN_SEEDS = 3
MAX_RETURN = 1000.0
# Budget tracks: a result goes to the smallest whose limit holds its env steps.
BUDGETS = {"300k": 300_000, "1M": 1_000_000}
# Background -> the track family it is scored in; the generalization track scores *-textured-heldout.
FAMILIES = {"black": "black", "textured": "textured", "textured-heldout": "generalization", "default": "default"}
TOP_LEVEL = {
    "schema_version": int,
    "method": str,
    "authors": list,
    "code_url": str,
    "description": str,
    "results": dict,
}


@dataclass(frozen=True)
class Track:
    observation: str
    family: str
    budget: str

    @property
    def name(self) -> str:
        """The track as people read it: observation · family · budget."""
        return f"{self.observation} · {self.family} · {self.budget}"

    @property
    def slug(self) -> str:
        """The track as a file name: observation-family-budget."""
        return f"{self.observation}-{self.family}-{self.budget}"


def budget_track(env_steps: int) -> str | None:
    """The smallest budget track that ``env_steps`` fits in, or None if over every budget."""
    return next((name for name, limit in BUDGETS.items() if env_steps <= limit), None)


def track_of(task: registry.TaskSpec, env_steps: int) -> Track:
    """The leaderboard track of a result on ``task`` trained for ``env_steps``."""
    return Track(task.observation, FAMILIES[task.background], budget_track(env_steps) or "over budget")


def _type_name(kind) -> str:
    return {int: "an integer", str: "a string", list: "a list", dict: "an object", float: "a number"}[kind]


def validate(data: Any, source: str) -> list[str]:
    """Every problem of a submission, as ``"<source>: <field>: <what is wrong>; <the fix>"``."""
    problems: list[str] = []

    def problem(field: str, message: str) -> None:
        problems.append(f"{source}: {field}: {message}")

    if not isinstance(data, dict):
        return [f"{source}: not a JSON object; see leaderboard/example_submission.json"]
    for key, kind in TOP_LEVEL.items():
        if key not in data:
            problem(key, "missing field")
        elif not isinstance(data[key], kind) or isinstance(data[key], bool):
            problem(key, f"must be {_type_name(kind)}, got {type(data[key]).__name__}")
    if data.get("schema_version") not in (None, SCHEMA_VERSION) and isinstance(data.get("schema_version"), int):
        problem("schema_version", f"is {data['schema_version']}; this scorer reads version {SCHEMA_VERSION}")
    if isinstance(data.get("authors"), list) and not all(isinstance(a, str) for a in data["authors"]):
        problem("authors", "must be a list of strings")
    if "software" in data:
        _validate_software(data["software"], problem)
    if isinstance(data.get("results"), dict):
        if not data["results"]:
            problem("results", "no results; give at least one task id")
        for task_id, result in data["results"].items():
            _validate_result(
                task_id, result, lambda field, message, t=task_id: problem(f"results.{t}.{field}", message)
            )
    return problems


MAX_VERSION_LENGTH = 64


def _validate_software(software: Any, problem) -> None:
    """Optional ``software``: package -> version it was made with (``kpbench.software.versions()``)."""
    fix = 'give package names and version strings, e.g. {"mujoco": "4.0.1", "dm_control": "1.0.52"}'
    if not isinstance(software, dict):
        problem("software", f"must be an object; {fix}")
        return
    for name, version in software.items():
        if len(name) > MAX_VERSION_LENGTH or not (
            version is None or (isinstance(version, str) and len(version) <= MAX_VERSION_LENGTH)
        ):
            problem(
                f"software.{name[:MAX_VERSION_LENGTH]}",
                f"must be a version string of at most {MAX_VERSION_LENGTH} characters; {fix}",
            )


def _validate_result(task_id: str, result: Any, problem) -> None:
    task = None
    try:
        task = registry.spec(task_id)
    except UnknownTaskError as error:
        problem("task", f"unknown task id ({str(error).splitlines()[0]})")
    if task is not None:
        if f"-v{task.version}" not in task_id:
            problem("task", f"give the versioned id, {task.id}")
        elif task.version != registry.newest(task).version:
            problem("task", f"version {task.version} is not current; re-run on {registry.newest(task).id}")
    if not isinstance(result, dict):
        problem("", "must be an object with env_steps and seeds")
        return
    steps = result.get("env_steps")
    if steps is None:
        problem("env_steps", "missing field")
    elif not isinstance(steps, int) or isinstance(steps, bool) or steps <= 0:
        problem("env_steps", f"must be a positive integer, got {steps!r}")
    elif budget_track(steps) is None:
        problem("env_steps", f"{steps:,} is above the largest track's limit ({max(BUDGETS.values()):,})")
    if task is not None and task.background == "textured-heldout":
        twin = task.id.replace("-textured-heldout-", "-textured-")
        if result.get("trained_on") != twin:
            problem("trained_on", f"generalization results must be trained on {twin}, got {result.get('trained_on')!r}")
    seeds = result.get("seeds")
    if seeds is None:
        problem("seeds", "missing field")
        return
    if not isinstance(seeds, list):
        problem("seeds", f"must be a list, got {type(seeds).__name__}")
        return
    if len(seeds) < MIN_SEEDS:
        problem("seeds", f"{len(seeds)} seed(s); at least {MIN_SEEDS} are required (5 or more recommended)")
    seen: set = set()
    for i, entry in enumerate(seeds):
        _validate_seed(entry, seen, lambda field, message, i=i: problem(f"seeds[{i}].{field}", message))


def _validate_seed(entry: Any, seen: set, problem) -> None:
    if not isinstance(entry, dict):
        problem("", "must be an object with seed and return")
        return
    seed, value = entry.get("seed"), entry.get("return")
    if seed is None:
        problem("seed", "missing field")
    elif not isinstance(seed, int) or isinstance(seed, bool):
        problem("seed", f"must be an integer, got {seed!r}")
    elif seed in seen:
        problem("seed", f"duplicate seed {seed}; each training seed once")
    else:
        seen.add(seed)
    if value is None:
        problem("return", "missing field")
    elif not isinstance(value, (int, float)) or isinstance(value, bool):
        problem("return", f"must be a number, got {value!r}")
    elif math.isnan(value):
        problem("return", "is NaN")
    elif not 0 <= value <= MAX_RETURN:
        problem("return", f"{value} is outside [0, {MAX_RETURN:.0f}] (dm_control returns)")
    if "policy" in entry and not isinstance(entry["policy"], str):
        problem("policy", "must be a path (string) to an .onnx file, relative to the submission")
    curve = entry.get("curve")
    if curve is not None and not (isinstance(curve, list) and all(isinstance(p, list) and len(p) == 2 for p in curve)):
        problem("curve", "must be a list of [env_steps, return] pairs")
