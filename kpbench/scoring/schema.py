"""The leaderboard's submission format (schema version 2) and its validation.

A submission is one JSON file (``leaderboard/submissions/*.json``; a full example is
``leaderboard/example_submission.json``)::

    {"schema_version": 2, "method": "...", "authors": ["..."], "code_url": "https://...",
     "description": "...",
     "software": {"mujoco": "4.0.1", "dm_control": "1.0.52", ...},  (optional)
     "results": {
        "walker-learned-kp-v2": {
           "env_steps": 1000000,
           "seeds": [{"seed": 0,
                      "policy": "policies/walker-0.onnx",           (relative to the file; ranked only with it)
                      "return": 702.4,                              (optional: the submitter's claim)
                      "curve": [[100000, 210.0], [200000, 350.2]]}, (optional)
                     ...]},
        "walker-learned-kp-textured-heldout-v2": {"trained_on": "walker-learned-kp-textured-v2", ...}}}

What the board ranks is kpbench's own measurement of each seed's ``policy``
(``kpbench.scoring.measurement``); ``return``, the submitter's own mean evaluation return, is
shown beside it and used for nothing else. Version 2 made ``return`` optional (version 1 ranked
it); a version-1 file is refused with the fix.

Task ids: each names one of kpbench's built-in tasks (``built_in_problem``: a plug-in's tasks
are usable through ``kpbench.make`` but never ranked, so the board does not depend on what its
scorer has installed), in its versioned spelling; two spellings of one task in one file (such
as ``walker-joints-v0`` and ``walker-joints-black-v0``) are refused, naming both, and everything
after validation looks results up by the canonical id (``canonical_results``).

``software`` (optional, recommended): the versions the results were made with, as
``kpbench.software.versions()`` gives them; the board shows each entry's MuJoCo and dm_control and
warns where they differ from the reference entries' (a MuJoCo release can change the dynamics).

Results on ``*-textured-heldout`` ids form the generalization track and must say ``trained_on``
the ``*-textured`` twin. Within one result, each seed names its own policy file: a seed is an
independent training run (``board.load`` also refuses two seeds whose files have one sha256).
``reference`` (optional, boolean) is kpbench's own: the board accepts ``true`` only from the
files ``leaderboard/references.json`` lists (``board.load``). Text fields, lists and counts have
limits (``TEXT_LIMITS``, ``MAX_*`` below) so that no file can stall the board;
``kpbench.scoring.reading`` limits the file itself. ``validate`` reports every problem at once
(the first ``MAX_PROBLEMS``), each naming the file and field.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from typing import Any

from kpbench import registry
from kpbench.errors import UnknownTaskError
from kpbench.observations import BUILT_IN
from kpbench.spec import BUDGETS

SCHEMA_VERSION = 2
MIN_SEEDS = 3
MAX_RETURN = 1000.0
# Budget tracks (kpbench.spec.BUDGETS): a result goes to the smallest whose limit holds its env steps.
# Background -> the track family it is scored in; the generalization track scores *-textured-heldout.
FAMILIES = {"black": "black", "textured": "textured", "textured-heldout": "generalization", "default": "default"}
MAX_SEEDS = 100
MAX_TASKS = 100  # more than kpbench registers
MAX_AUTHORS = 50
MAX_CURVE_POINTS = 1_000
MAX_PROBLEMS = 50  # reported per file: enough to fix, never a page of thousands
# Characters per text field: a method name must fit a table cell and a plot's axis.
TEXT_LIMITS = {"method": 100, "authors": 100, "code_url": 500, "description": 2_000}
MAX_ID_LENGTH = 100  # task ids (and trained_on)
MAX_PATH_LENGTH = 500  # seeds[i].policy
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
    """Where a result is ranked. ``superseded`` is the task's version when a newer one exists
    (None: current): results on an older version keep their own track, beside the current one and
    never mixed with it, as an old Gymnasium id keeps its meaning."""

    observation: str
    family: str
    budget: str
    superseded: int | None = None

    @property
    def name(self) -> str:
        """The track as people read it: observation · family · budget (· vN, superseded)."""
        old = "" if self.superseded is None else f" · v{self.superseded}, superseded"
        return f"{self.observation} · {self.family} · {self.budget}{old}"

    @property
    def slug(self) -> str:
        """The track as a file name: observation-family-budget(-vN)."""
        old = "" if self.superseded is None else f"-v{self.superseded}"
        return f"{self.observation}-{self.family}-{self.budget}{old}"


_SLUG = re.compile(
    "({})-({})-({})(-v[0-9]+)?".format(
        *("|".join(map(re.escape, names)) for names in ([p.name for p in BUILT_IN], set(FAMILIES.values()), BUDGETS))
    )
)


def is_track_slug(text: str) -> bool:
    """Whether ``text`` is a ``Track.slug`` that some board could have (built-in observation,
    family, budget, perhaps a superseded version): what ``kpbench score`` may treat as its own."""
    return _SLUG.fullmatch(text) is not None


def budget_track(env_steps: int) -> str | None:
    """The smallest budget track that ``env_steps`` fits in, or None if over every budget."""
    return next((name for name, limit in BUDGETS.items() if env_steps <= limit), None)


def track_of(task: registry.TaskSpec, env_steps: int) -> Track:
    """The leaderboard track of a result on ``task`` trained for ``env_steps``."""
    superseded = None if task.version == registry.newest(task).version else task.version
    return Track(task.observation, FAMILIES[task.background], budget_track(env_steps) or "over budget", superseded)


def built_in_problem(task: registry.TaskSpec) -> str | None:
    """Why ``task`` cannot be a leaderboard track (None if it can): only kpbench's built-in
    observations are ranked."""
    if task.observation in {provider.name for provider in BUILT_IN}:
        return None
    return (
        f"{task.id} is a plug-in's task (observation {task.observation!r}); the board ranks "
        "kpbench's built-in tasks only (`kpbench list`)"
    )


def canonical_results(data: dict[str, Any]) -> dict[str, Any]:
    """A valid submission's results keyed by canonical task id (``validate`` refuses two
    spellings of one task, so none is lost)."""
    return {registry.spec(task_id).id: result for task_id, result in data["results"].items()}


def _type_name(kind) -> str:
    return {int: "an integer", str: "a string", list: "a list", dict: "an object", float: "a number"}[kind]


def _shown(value: Any) -> str:
    """``repr(value)``, cut short: a problem message never repeats a megabyte of the file."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


# Newlines, tabs and other control characters, and Unicode's line and paragraph separators.
_NOT_ONE_LINE = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")


# Characters that change how the text around them shows without showing themselves: bidi
# embeddings, overrides and isolates (a reversed method name), zero-width spaces and joiners,
# direction marks and the byte-order mark.
_INVISIBLE = re.compile(r"[\u200b-\u200f\u202a-\u202e\u2060-\u2069\ufeff]")


def _invisible(character: str) -> bool:
    """Unicode's format characters (soft hyphen, tags, bidi marks...) and blank letters (Hangul fillers)."""
    import unicodedata

    return unicodedata.category(character) == "Cf" or character in "\u115f\u1160\u3164\uffa0"


def _key(name: str) -> str:
    """A task id as a problem's field names it: as given, or quoted and cut short if unusual."""
    return name if len(name) <= MAX_ID_LENGTH and not _NOT_ONE_LINE.search(name) else _shown(name)


def _text_problem(value: str, limit: int, one_line: bool = True) -> str | None:
    if len(value) > limit:
        return f"{len(value):,} characters; at most {limit:,}"
    if one_line and _NOT_ONE_LINE.search(value):
        return "must be one line: no newlines, tabs or other control characters"
    if found := next((c for c in value if _INVISIBLE.match(c) or _invisible(c)), None):
        return (
            f"holds U+{ord(found):04X}, an invisible or direction-changing character (the board would "
            "show other text than the file reads); remove it"
        )
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:  # a lone surrogate (JSON's "\ud800"): the board could not write it
        return "holds a lone UTF-16 surrogate (\\ud800-\\udfff), which is no character; remove it"
    return None


def validate(data: Any, source: str) -> list[str]:
    """Every problem of a submission (the first ``MAX_PROBLEMS``, then how many more), each as
    ``"<source>: <field>: <what is wrong>; <the fix>"``; empty if it is valid. ``data`` is as
    ``reading.parse`` gives it (numbers bounded)."""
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
        elif key in TEXT_LIMITS and kind is str:
            message = _text_problem(data[key], TEXT_LIMITS[key], one_line=key != "description")
            if message:
                problem(key, message)
    if data.get("schema_version") not in (None, SCHEMA_VERSION) and isinstance(data.get("schema_version"), int):
        fix = "; set it to 2: claims are optional now and the board ranks its own measurements"
        problem(
            "schema_version",
            f"is {data['schema_version']}; this scorer reads version {SCHEMA_VERSION}"
            + (fix if data["schema_version"] == 1 else ""),
        )
    if isinstance(data.get("authors"), list):
        _validate_authors(data["authors"], problem)
    if "reference" in data and not isinstance(data["reference"], bool):
        problem("reference", f"must be true or false, got {_shown(data['reference'])}; leave it out")
    if "software" in data:
        _validate_software(data["software"], problem)
    if isinstance(data.get("results"), dict):
        if not data["results"]:
            problem("results", "no results; give at least one task id")
        if len(data["results"]) > MAX_TASKS:
            problem("results", f"{len(data['results'])} tasks; at most {MAX_TASKS}")
        spellings: dict[str, str] = {}
        for task_id, result in list(data["results"].items())[:MAX_TASKS]:
            field = f"results.{_key(task_id)}"
            canonical = _validate_result(
                task_id, result, lambda name, message, f=field: problem(f"{f}.{name}", message)
            )
            if canonical in spellings:
                problem(
                    field,
                    f"{_key(task_id)} and {_key(spellings[canonical])} are one task, {canonical}; "
                    "give each task once, under its id",
                )
            elif canonical is not None:
                spellings[canonical] = task_id
    if len(problems) > MAX_PROBLEMS:
        more = len(problems) - MAX_PROBLEMS
        problems = [*problems[:MAX_PROBLEMS], f"{source}: ... and {more:,} more problem(s); fix these first"]
    return problems


def _validate_authors(authors: list, problem) -> None:
    if len(authors) > MAX_AUTHORS:
        problem("authors", f"{len(authors)} names; at most {MAX_AUTHORS}")
    elif not all(isinstance(a, str) for a in authors):
        problem("authors", "must be a list of strings")
    else:
        for i, name in enumerate(authors):
            message = _text_problem(name, TEXT_LIMITS["authors"])
            if message:
                problem(f"authors[{i}]", message)


MAX_VERSION_LENGTH = 64


def _validate_software(software: Any, problem) -> None:
    """Optional ``software``: package -> version it was made with (``kpbench.software.versions()``)."""
    fix = 'give package names and version strings, e.g. {"mujoco": "4.0.1", "dm_control": "1.0.52"}'
    if not isinstance(software, dict):
        problem("software", f"must be an object; {fix}")
        return
    if len(software) > MAX_VERSION_LENGTH:
        problem("software", f"{len(software)} packages; at most {MAX_VERSION_LENGTH}")
        return
    for name, version in software.items():
        if len(name) > MAX_VERSION_LENGTH or not (
            version is None or (isinstance(version, str) and len(version) <= MAX_VERSION_LENGTH)
        ):
            problem(
                f"software.{_key(name)}",
                f"must be a version string of at most {MAX_VERSION_LENGTH} characters; {fix}",
            )


def _validate_result(task_id: str, result: Any, problem) -> str | None:
    """Checks one result; returns its task's canonical id (None if the id is unknown)."""
    task = None
    if len(task_id) > MAX_ID_LENGTH:
        problem("task", f"a task id of {len(task_id):,} characters; kpbench's ids are at most {MAX_ID_LENGTH}")
    elif _NOT_ONE_LINE.search(task_id):
        problem("task", f"unknown task id {_shown(task_id)}; `kpbench list` shows the ids")
    else:
        try:
            task = registry.spec(task_id)
        except UnknownTaskError as error:
            problem("task", f"unknown task id ({str(error).splitlines()[0]})")
    if task is not None:
        if f"-v{task.version}" not in task_id:
            problem("task", f"give the versioned id, {task.id}")
        if message := built_in_problem(task):
            problem("task", message)
    canonical = None if task is None else task.id
    if not isinstance(result, dict):
        problem("", "must be an object with env_steps and seeds")
        return canonical
    steps = result.get("env_steps")
    if steps is None:
        problem("env_steps", "missing field")
    elif not isinstance(steps, int) or isinstance(steps, bool) or steps <= 0:
        problem("env_steps", f"must be a positive integer, got {_shown(steps)}")
    elif budget_track(steps) is None:
        problem("env_steps", f"{steps:,} is above the largest track's limit ({max(BUDGETS.values()):,})")
    if task is not None and task.background == "textured-heldout":
        twin = task.id.replace("-textured-heldout-", "-textured-")
        trained_on = result.get("trained_on")
        if not (isinstance(trained_on, str) and _canonical(trained_on) == twin):
            problem(
                "trained_on",
                f"generalization results must be trained on {twin}, got {_shown(result.get('trained_on'))}",
            )
    seeds = result.get("seeds")
    if seeds is None:
        problem("seeds", "missing field")
        return canonical
    if not isinstance(seeds, list):
        problem("seeds", f"must be a list, got {type(seeds).__name__}")
        return canonical
    if len(seeds) < MIN_SEEDS:
        problem("seeds", f"{len(seeds)} seed(s); at least {MIN_SEEDS} are required (5 or more recommended)")
    if len(seeds) > MAX_SEEDS:
        problem("seeds", f"{len(seeds)} seeds; at most {MAX_SEEDS}")
        return canonical
    seen: set = set()
    files: dict[str, int] = {}
    for i, entry in enumerate(seeds):
        _validate_seed(entry, seen, lambda field, message, i=i: problem(f"seeds[{i}].{field}", message))
        policy = entry.get("policy") if isinstance(entry, dict) else None
        if isinstance(policy, str) and len(policy) <= MAX_PATH_LENGTH:
            name = os.path.normpath(policy)
            if name in files:
                problem(
                    f"seeds[{i}].policy",
                    f"the file seeds[{files[name]}] names; a seed is an independent training run: ship its own policy",
                )
            files.setdefault(name, i)
    return canonical


def _canonical(task_id: str) -> str | None:
    """The canonical id of ``task_id``, None if unknown or longer than any kpbench id (a version
    of thousands of digits is not a number Python reads)."""
    if len(task_id) > MAX_ID_LENGTH:
        return None
    try:
        return registry.spec(task_id).id
    except UnknownTaskError:
        return None


def _validate_seed(entry: Any, seen: set, problem) -> None:
    if not isinstance(entry, dict):
        problem("", "must be an object with seed and policy")
        return
    seed, value = entry.get("seed"), entry.get("return")
    if seed is None:
        problem("seed", "missing field")
    elif not isinstance(seed, int) or isinstance(seed, bool):
        problem("seed", f"must be an integer, got {_shown(seed)}")
    elif seed in seen:
        problem("seed", f"duplicate seed {_shown(seed)}; each training seed once")
    else:
        seen.add(seed)
    if "return" not in entry:
        pass  # the claim is optional: the board ranks its own measurement
    elif value is None:
        problem("return", "must be a number, got null; leave the field out to claim nothing")
    elif not isinstance(value, (int, float)) or isinstance(value, bool):
        problem("return", f"must be a number, got {_shown(value)}")
    elif isinstance(value, float) and math.isnan(value):
        problem("return", "is NaN")
    elif not 0 <= value <= MAX_RETURN:
        problem("return", f"{_shown(value)} is outside [0, {MAX_RETURN:.0f}] (dm_control returns)")
    if "policy" in entry:
        policy = entry["policy"]
        if not isinstance(policy, str):
            problem("policy", "must be a path (string) to an .onnx file, relative to the submission")
        elif message := _text_problem(policy, MAX_PATH_LENGTH):
            problem("policy", f"{message} (a path relative to the submission)")
    curve = entry.get("curve")
    if curve is not None:
        if not (isinstance(curve, list) and all(_is_point(p) for p in curve)):
            problem("curve", "must be a list of [env_steps, return] pairs of numbers")
        elif len(curve) > MAX_CURVE_POINTS:
            problem("curve", f"{len(curve):,} points; at most {MAX_CURVE_POINTS:,}")


def _is_point(point: Any) -> bool:
    return (
        isinstance(point, list)
        and len(point) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in point)
    )
