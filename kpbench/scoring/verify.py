"""``kpbench score --verify``: re-run submitted ONNX policies (onnxruntime; nothing unpickled) on
held-out evaluation seeds, and mark a result verified only when every seed has a policy whose
re-run agrees with its claimed return under ``rule`` (a re-run of 10 to 50 episodes, sized by the
policy's spread; a claim at most three standard errors of the difference, within [50, 300],
above the re-run mean).

Held-out seeds start at ``VERIFY_SEED``, above the seeds kpbench trains on (< 10^9) and
evaluates on during training (10^9 + i), so a policy is never checked on an episode it was
selected on. Each policy is read from inside the submission's folder (``policies``) and run in
a worker with time and memory limits (``sandbox``): a failure is that seed's reason, and the other
results are still verified. Outcomes are kept in ``verification.json`` beside the leaderboard,
written after each result, keyed by the submission file's sha256 and recording each policy
file's sha256: a mark is shown only while the file and every policy it names are unchanged.

A result that was verified before under the same rule, with the same seeds, claims and policy
files (by sha256), keeps its mark without a re-run (``reusable``), even when other results of its
file changed: the re-run is deterministic (fixed held-out seeds, deterministic policies), so it
would repeat the same episodes. ``reuse=False`` re-runs everything.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from kpbench.fileio import write_json_atomic
from kpbench.scoring import policies, rule, sandbox
from kpbench.scoring.board import Submission

VERIFY_SEED = 2_000_000_000
TOLERANCE = rule.FLOOR  # the least a claim may be off by (what the board's legend quotes)
VERIFICATION_FILE = "verification.json"
VERIFIED = "verified"
RERUN = "re-run kpbench score --verify"


def verify_seed(submission: Submission, task_id: str, entry: dict, first: int, limits: sandbox.Limits) -> dict:
    """One seed's re-run: its claim, policy digest, re-run mean, episodes, spread, tolerance and
    ``agrees``, or ``error`` with the reason it could not be re-run."""
    detail = {"seed": entry["seed"], "claimed": entry["return"]}
    try:
        policy = policies.read_policy(submission.path, entry["policy"], submission.is_reference)
        detail["policy_sha256"] = hashlib.sha256(policy).hexdigest()
        returns = rule.rerun(
            lambda n, start: sandbox.episode_returns(task_id, policy, n, VERIFY_SEED + start, limits),
            entry["return"],
            first,
        )
    except (policies.PolicyPathError, sandbox.SandboxError) as error:
        return {**detail, "error": str(error)}
    agreed, allowed = rule.agrees(entry["return"], returns)
    return {
        **detail,
        "reevaluated": round(float(np.mean(returns)), 2),
        "episodes": len(returns),
        "episode_std": round(rule.spread(returns), 2),
        "tolerance": round(allowed, 2),
        "agrees": agreed,
    }


def verify_result(
    submission: Submission,
    task_id: str,
    first: int = rule.FIRST_EPISODES,
    limits: sandbox.Limits = sandbox.DEFAULT_LIMITS,
) -> tuple[str, list[dict]]:
    """("verified" | "failed: <why>" | "no policies", the details of each seed re-run): the seeds in
    order, up to the first that fails."""
    seeds = submission.data["results"][task_id]["seeds"]
    if not all("policy" in s for s in seeds):
        return "no policies", []
    details = []
    for entry in seeds:
        d = verify_seed(submission, task_id, entry, first, limits)
        details.append(d)
        # one failed seed fails the result: the rest need not spend the verifier's time
        if "error" in d:
            return f"failed: seed {d['seed']}: {d['error']}", details
        if not d["agrees"]:
            return (
                f"failed: seed {d['seed']} claims {d['claimed']:.1f}, re-evaluated {d['reevaluated']:.1f} over "
                f"{d['episodes']} episodes (tolerance {d['tolerance']:.0f})"
            ), details
    return VERIFIED, details


def load_cache(out: Path) -> dict:
    """The verification results recorded in ``out`` (empty if none yet)."""
    path = out / VERIFICATION_FILE
    return json.loads(path.read_text()) if path.is_file() else {}


def load_marks(folders: list[Path]) -> dict:
    """The marks kept in each folder's ``verification.json``, later folders' over earlier ones:
    a board written outside ``leaderboard/`` shows the marks kept there."""
    marks: dict = {}
    for folder in dict.fromkeys(Path(f).resolve() for f in folders):
        marks.update(load_cache(folder))
    return marks


def rule_constants(episodes: int) -> dict:
    """What a re-run's outcome depends on besides the policies and claims: recorded with it."""
    constants = {"first_episodes": episodes, "max_episodes": rule.MAX_EPISODES, "target_se": rule.TARGET_SE}
    return constants | {"k": rule.K, "floor": rule.FLOOR, "cap": rule.CAP, "claim_episodes": rule.CLAIM_EPISODES}


def reusable(cache: dict, submission: Submission, task_id: str, constants: dict) -> tuple[str, dict] | None:
    """(sha256 of the file it was recorded for, record) of a verified outcome in ``cache`` for
    ``task_id`` under ``constants``, from held-out seed ``VERIFY_SEED``, whose seeds, claims and
    policy digests are exactly those of ``submission``'s result now; None if there is none."""
    wanted = []
    for entry in submission.data["results"][task_id]["seeds"]:
        if "policy" not in entry:
            return None
        digest = policies.policy_sha256(submission.path, entry["policy"], submission.is_reference)
        if digest is None:
            return None
        wanted.append((entry["seed"], entry["return"], digest))
    for sha, recorded in cache.items():
        record = recorded.get("results", {}).get(task_id, {})
        if record.get("status") != VERIFIED or record.get("rule") != constants or record.get("seed") != VERIFY_SEED:
            continue
        found = [(d.get("seed"), d.get("claimed"), d.get("policy_sha256")) for d in record.get("details", [])]
        if found == wanted:
            return sha, record
    return None


def verify(
    submissions: list[Submission],
    out: Path,
    episodes: int = rule.FIRST_EPISODES,
    log=print,
    marks: dict | None = None,
    limits: sandbox.Limits = sandbox.DEFAULT_LIMITS,
    reuse: bool = True,
) -> dict:
    """Re-runs every result with policies (starting with ``episodes`` episodes each), except,
    with ``reuse``, those ``reusable`` finds verified already; returns the updated marks
    (``marks``, default ``out``'s), written to ``out`` after each result so that an interrupted
    run keeps the results it finished."""
    cache = dict(load_cache(out) if marks is None else marks)
    constants = rule_constants(episodes)
    for submission in submissions:
        earlier = cache  # rebound below, never changed: where unchanged results find their marks
        # an edited file's old marks can never apply again as a whole: drop them
        cache = {sha: entry for sha, entry in cache.items() if entry["file"] != submission.path.name}
        record: dict = {}
        cache[submission.sha256] = {"file": submission.path.name, "results": record}
        for task_id in submission.data["results"]:
            found = reusable(earlier, submission, task_id, constants) if reuse else None
            if found is not None:
                record[task_id] = {**found[1], "reused_from": found[0]}
                status = f"{VERIFIED} (unchanged since it was re-run)"
            else:
                status, details = verify_result(submission, task_id, episodes, limits)
                record[task_id] = {"status": status, "details": details, "seed": VERIFY_SEED, "rule": constants}
            write_json_atomic(out / VERIFICATION_FILE, cache, sort_keys=True)
            log(f"verify {submission.path.name} {task_id}: {status}")
    write_json_atomic(out / VERIFICATION_FILE, cache, sort_keys=True)
    return cache


def current_status(submission: Submission, task_id: str, record: dict) -> str:
    """A recorded outcome as it stands now: "verified" only while every seed of the result names
    a policy whose file still has the sha256 recorded when it was re-run."""
    status = record.get("status", "not verified")
    if status != VERIFIED:
        return status
    recorded = {d.get("seed"): d.get("policy_sha256") for d in record.get("details", [])}
    for entry in submission.data["results"][task_id]["seeds"]:
        if "policy" not in entry:
            return "no policies"
        digest = recorded.get(entry["seed"])
        if digest is None:
            return f"not verified: no policy digest recorded for seed {entry['seed']}; {RERUN}"
        if policies.policy_sha256(submission.path, entry["policy"], submission.is_reference) != digest:
            return f"not verified: seed {entry['seed']}'s policy is missing or changed since it was re-run; {RERUN}"
    return VERIFIED


def statuses(cache: dict, submissions: list[Submission]) -> dict[str, dict[str, str]]:
    """sha256 -> task id -> status, for those of ``submissions`` with recorded outcomes, as they
    stand now (what ``board.score`` reads)."""
    found = {}
    for submission in submissions:
        if submission.sha256 in cache:
            found[submission.sha256] = {
                task_id: current_status(submission, task_id, record)
                for task_id, record in cache[submission.sha256].get("results", {}).items()
                if task_id in submission.data["results"]
            }
    return found
