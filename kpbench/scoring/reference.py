"""The reference baselines as leaderboard submissions, made from ``baselines/results/*.json``.

By default each task at its final budget, with the ONNX policies (so that it can be measured:
the board ranks kpbench's measurements of them; the returns are the runs' own, shown beside). With
``budget``, the tasks whose runs went further, taken at their evaluation at ``budget`` env steps:
with a fixed learning rate and nothing else tied to the run length, a 1M-step run's policy at 300k
is what a 300k-step run with the same seed would have produced. They carry the policy the run
kept at that budget (``policies_at``) where it kept one, and let shorter-budget entries be
compared with PPO at their own budget.

The board takes a file as a reference only if ``leaderboard/references.json`` lists its name and
sha256 (``board.load``); ``submission`` records what it writes there when given the listing.

The reference results that the board ranks also ship with the package (``REFERENCE_BOARD``,
``reference_board.json``, made by ``board_data`` from the leaderboard's reference submissions and
measurement records): a ``kpbench score FILE`` outside a clone compares the file with them
(``shipped``). Only measured results ship (their records verbatim, so the board checks them as
it checks its own); the claimed, unmeasured ones are counted and left out. ``kpbench score``
rewrites the file whenever it writes the repository's own board, and a test checks that it equals
what the committed leaderboard gives."""

from __future__ import annotations

import json
import os
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from kpbench import registry, software
from kpbench.errors import KpbenchError, MissingFileError
from kpbench.fileio import write_json_atomic
from kpbench.scoring import board, measurement
from kpbench.scoring.board import record_reference
from kpbench.scoring.schema import MIN_SEEDS, SCHEMA_VERSION

METHOD = "PPO (rsl-rl, the study's Table 1)"
REPOSITORY = "https://github.com/kpbench/kpbench"  # the project, as the submissions' code_url
REFERENCE_BOARD = Path(__file__).with_name("reference_board.json")
BOARD_FORMAT = 1
# Where the shipped board's sources are in the repository (they do not exist outside a clone).
BOARD_SOURCES = ("leaderboard/references.json", "leaderboard/measurements.json")


def common_software(results: list[dict]) -> dict[str, str | None]:
    """The versions the results were made with: each package's version where all agree, else the
    versions joined by " / ". Results made on different simulators are refused: their returns
    come from different dynamics and cannot be one entry."""
    versions: dict[str, str | None] = {}
    for name in software.RECORDED:
        found = sorted({str(r.get("software", {}).get(name)) for r in results})
        if name in software.SIMULATOR and len(found) > 1:
            raise KpbenchError(f"reference results were made with {name} {', '.join(found)}: re-run them on one")
        versions[name] = " / ".join(found) if found != ["None"] else None
    return versions


def _generalization(task_id: str, steps: int, runs: list[dict], seeds: list[dict]) -> dict[str, dict]:
    """The generalization entry of a ``textured`` task whose every run was also evaluated on its
    ``textured-heldout`` twin (``kpbench train`` does so): the same policies, their held-out returns."""
    heldout = [r.get("heldout") for r in sorted(runs, key=lambda r: r["seed"]) if r["env_steps"] == steps]
    if not heldout or None in heldout or len(heldout) != len(seeds):
        return {}
    twin = {h["task"] for h in heldout}
    if len(twin) != 1:
        raise KpbenchError(f"{task_id}: its runs were evaluated on different held-out tasks {sorted(twin)}")
    held = [{**seed, "return": round(h["mean"], 3)} for seed, h in zip(seeds, heldout)]
    held = [{k: v for k, v in seed.items() if k != "curve"} for seed in held]  # curves are on textured
    return {twin.pop(): {"env_steps": steps, "trained_on": task_id, "seeds": held}}


def _on_the_board(task: registry.TaskSpec) -> bool:
    """Whether ``task`` is its task's newest version or the one just before it."""
    versions = sorted(
        other.version
        for other in map(registry.spec, registry.list_tasks(all_versions=True))
        if registry.newest(other).id == registry.newest(task).id
    )
    return task.version in versions[-2:]


def submission(
    results: str | os.PathLike,
    out: str | os.PathLike,
    budget: int | None = None,
    references: str | os.PathLike | None = None,
) -> dict:
    """Writes the reference submission for ``budget`` env steps (default: each task's final
    budget, with policies) to ``out``, and records it in the reference listing ``references``
    (if given; ``board.references_path``); returns the submission. Policy paths are relative to
    ``out``'s folder. Each task's newest version goes in, and the one it superseded, which the
    board ranks in its own track so that the change a version made shows; older ones stay in
    baselines/RESULTS.md only."""
    out = Path(out)
    if not Path(results).is_dir():
        raise MissingFileError(f"{results}: no such folder (expected result files, from kpbench baselines collect)")
    runs: dict[str, list[dict]] = defaultdict(list)
    for path in sorted(Path(results).glob("*.json")):
        result = json.loads(path.read_text())
        if result["task"].get("include_confidence"):
            continue  # a study of the observation, not a benchmark task: no leaderboard entry
        runs[result["task"]["id"]].append({**result, "_path": path})
    entries = {}
    for task_id, task_runs in sorted(runs.items()):
        if not _on_the_board(registry.spec(task_id)):
            continue
        final = min(r["env_steps"] for r in task_runs)
        if budget is not None and final <= budget:
            continue  # the default submission has it at its own budget
        steps = budget or final
        seeds = []
        for r in sorted(task_runs, key=lambda r: r["seed"]):
            at = next((e for e in r["evaluations"] if e["env_steps"] == steps), None)
            if at is None:
                continue
            entry = {"seed": r["seed"], "return": round(at["mean"], 3)}
            entry["curve"] = [
                [e["env_steps"], round(e["mean"], 3)] for e in r["evaluations"] if e["env_steps"] <= steps
            ]
            kept = {at["env_steps"]: at["policy"] for at in r.get("policies_at", [])}
            policy = r["policy"] if steps == r["env_steps"] else kept.get(steps)
            if policy is not None:
                entry["policy"] = os.path.relpath((r["_path"].parent / policy).resolve(), out.parent.resolve())
            seeds.append(entry)
        if len(seeds) >= MIN_SEEDS:  # a task still short of seeds waits for its runs
            entries[task_id] = {"env_steps": steps, "seeds": seeds}
            if budget is None:
                entries.update(_generalization(task_id, steps, task_runs, seeds))
    data = {
        "schema_version": SCHEMA_VERSION,
        "method": METHOD if budget is None else f"{METHOD} @ {budget:,} steps",
        "authors": ["kpbench maintainers"],
        "code_url": REPOSITORY,
        "description": "kpbench's reference baselines: rsl-rl-lib's OnPolicyRunner with baselines/ppo.toml "
        "(lr 3e-4, gamma 0.99, 2x256 ReLU, 4,000 steps per update, clip 0.2, entropy 1e-4, observation "
        "normalization); evaluation return = mean of 10 deterministic episodes per training seed.",
        "reference": True,
        "software": common_software([r for task_id in entries for r in runs[task_id]]),
        "results": entries,
    }
    write_json_atomic(out, data, end="\n")
    if references is not None:
        record_reference(out, references)
    return data


def repository_url(path: str) -> str:
    """The full URL of the repository file ``path`` (relative to the repository's root)."""
    return f"{REPOSITORY}/blob/main/{path}"


def board_data(submissions: str | os.PathLike) -> dict:
    """The reference board that ships with the package, made from the leaderboard of the
    submissions folder ``submissions``: each reference submission its ``references.json``
    lists, with its measured results (claims, policy sha256s) and their measurement records;
    its other results are only named (``not_measured``). Raises ``KpbenchError`` where a listed
    reference is missing or rejected."""
    folder = Path(submissions)
    listing = board.read_references(board.references_path(folder))
    missing = [name for name in sorted(listing) if not (folder / name).is_file()]
    if missing:
        raise MissingFileError(f"{folder}: the listed reference submission(s) {', '.join(missing)} are missing")
    accepted, rejected = board.load([folder / name for name in sorted(listing)], listing)
    if rejected:
        raise KpbenchError(f"{rejected[0].problems[0]}; the reference board is made from valid references only")
    records = measurement.load(folder.parent)
    references, kept = [], {}
    for reference in accepted:
        results, not_measured = {}, []
        for task_id, result in sorted(reference.results.items()):
            if isinstance(board.measured(reference, task_id, records), str):
                not_measured.append(task_id)
                continue
            seeds = []
            for entry, policy in zip(result["seeds"], reference.policies[task_id]):
                name = measurement.key(task_id, policy.sha256)
                kept[name] = records.measurements[name]
                seeds.append({"seed": entry["seed"], "return": entry.get("return"), "policy_sha256": policy.sha256})
            results[task_id] = {"env_steps": result["env_steps"], "seeds": seeds}
        references.append(
            {
                "file": reference.path.name,
                "sha256": reference.sha256,
                "method": reference.method,
                "software": reference.software,
                "results": results,
                "not_measured": not_measured,
            }
        )
    return {
        "format": BOARD_FORMAT,
        "made_from": list(BOARD_SOURCES),
        "references": references,
        "measurements": dict(sorted(kept.items())),
    }


def write_board(submissions: str | os.PathLike, out: str | os.PathLike | None = None) -> Path:
    """Writes ``board_data(submissions)`` to ``out`` (default: ``REFERENCE_BOARD``, the package's
    own file); returns its path."""
    out = Path(out or REFERENCE_BOARD)
    write_json_atomic(out, board_data(submissions), indent=None, end="\n")
    return out


@dataclass
class Shipped:
    """The reference board as the board takes it: the reference submissions with a measured
    result (those results only) and the measurement records of their policies."""

    submissions: list[board.Submission]
    records: measurement.Records
    not_measured: int  # reference results left out: claimed, not measured yet
    path: Path


def shipped(path: str | os.PathLike | None = None) -> Shipped:
    """The reference board shipped with the package (``REFERENCE_BOARD``, or the one at
    ``path``); raises ``KpbenchError`` where it cannot be read (a broken install)."""
    path = Path(path or REFERENCE_BOARD)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if data.get("format") != BOARD_FORMAT:
            raise ValueError(f"format {data.get('format')!r}, not {BOARD_FORMAT}")
        submissions = []
        for item in data["references"]:
            results = {
                task_id: {
                    "env_steps": r["env_steps"],
                    "seeds": [{k: s[k] for k in ("seed", "return")} for s in r["seeds"]],
                }
                for task_id, r in item["results"].items()
            }
            content = {"method": item["method"], "software": item["software"], "reference": True, "results": results}
            submission = board.Submission(Path(item["file"]), content, item["sha256"], is_reference=True)
            submission.policies = {
                registry.spec(task_id).id: [board.PolicyFile(s["policy_sha256"]) for s in r["seeds"]]
                for task_id, r in item["results"].items()
            }
            if results:
                submissions.append(submission)
        left_out = sum(len(item["not_measured"]) for item in data["references"])
        return Shipped(submissions, measurement.Records(dict(data["measurements"]), {}), left_out, path)
    except (OSError, ValueError, KeyError, TypeError, AttributeError, KpbenchError) as error:
        raise KpbenchError(
            f"{path}: the reference board shipped with kpbench cannot be read ({error}); reinstall kpbench, "
            "or pass --no-references"
        ) from None
