"""The reference baselines as leaderboard submissions, made from ``baselines/results/*.json``.

By default each task at its final budget, with the ONNX policies (so that it can be measured:
the board ranks kpbench's measurements of them; the returns are the runs' own, shown beside). With
``budget``, the tasks whose runs went further, taken at their evaluation at ``budget`` env steps:
with a fixed learning rate and nothing else tied to the run length, a 1M-step run's policy at 300k
is what a 300k-step run with the same seed would have produced. They carry the policy the run
kept at that budget (``policies_at``) where it kept one, and let shorter-budget entries be
compared with PPO at their own budget.

The board takes a file as a reference only if ``leaderboard/references.json`` lists its name and
sha256 (``board.load``); ``submission`` records what it writes there when given the listing."""

from __future__ import annotations

import json
import os
from collections import defaultdict
from pathlib import Path

from kpbench import registry, software
from kpbench.errors import KpbenchError, MissingFileError
from kpbench.fileio import write_json_atomic
from kpbench.scoring.board import record_reference
from kpbench.scoring.schema import MIN_SEEDS, SCHEMA_VERSION

METHOD = "PPO (rsl-rl, the study's Table 1)"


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


def submission(
    results: str | os.PathLike,
    out: str | os.PathLike,
    budget: int | None = None,
    references: str | os.PathLike | None = None,
) -> dict:
    """Writes the reference submission for ``budget`` env steps (default: each task's final
    budget, with policies) to ``out``, and records it in the reference listing ``references``
    (if given; ``board.references_path``); returns the submission. Policy paths are relative to
    ``out``'s folder. Tasks at an older version than the newest are left out, as the
    leaderboard would reject them."""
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
        task = registry.spec(task_id)
        if task.version != registry.newest(task).version:
            continue  # the leaderboard takes current versions only; the results stay for comparison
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
        "code_url": "https://github.com/kpbench/kpbench",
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
