"""How often ``kpbench score --verify``'s rule (kpbench/scoring/rule.py) errs, measured on the
reference policies of the joints and true-kp tasks in leaderboard/submissions/kpbench-ppo.json.

Each policy runs ``--pool`` episodes once, on the held-out seeds the verifier uses (in its
sandbox; about 10 minutes for 20 policies and 100 episodes on 2 busy cores). The rule's decisions
are then bootstrapped from those returns: a re-run draws its episodes from the pool, and so does an
honest claim (a 10-episode mean, as SUBMITTING.md asks). False reject: an honest claim, or the
committed claim, refused. False accept: an honest claim raised by 100, 200 or 300 return points
accepted, and the claim of 880 on walker-joints seed 4 (a policy that falls in about half its
episodes), which the rule before this one accepted against a 10-episode re-run mean of 442.
The same is measured for that old rule. Prints a table and writes JSON (default
leaderboard/verification-rates.json); ``--returns`` reuses an earlier JSON's pool.

    python scripts/verification_rates.py [--pool 100] [--replicates 2000] [--returns FILE] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from kpbench import registry
from kpbench.fileio import write_json_atomic
from kpbench.scoring import board, policies, rule, sandbox
from kpbench.scoring.verify import VERIFY_SEED

SUBMISSION = Path("leaderboard", "submissions", "kpbench-ppo.json")
OBSERVATIONS = ("joints", "true-kp")
SHIFTS = (100, 200, 300)
INFLATED = ("walker-joints-v0", 4, 880.0)  # the claim the old rule marked ✓
STEADY = 100  # a pool spread below which policies are summarized apart


def record(pool: int) -> list[dict]:
    """Each reference policy's returns over ``pool`` held-out episodes, with its claim."""
    (submission,), _ = board.load([SUBMISSION])
    recorded = []
    for task_id, result in submission.data["results"].items():
        if registry.spec(task_id).observation not in OBSERVATIONS:
            continue
        for entry in result["seeds"]:
            policy = policies.read_policy(submission.path, entry["policy"], True)
            returns = sandbox.episode_returns(task_id, policy, pool, VERIFY_SEED)
            print(f"{task_id} seed {entry['seed']}: mean {returns.mean():.1f} over {pool} episodes", flush=True)
            recorded.append(
                {"task": task_id, "seed": entry["seed"], "claim": entry["return"], "returns": list(returns)}
            )
    return recorded


def new_rule(claim: float, run: rule.Run) -> tuple[bool, int]:
    """kpbench's rule: whether ``claim`` agrees with its sequential re-run, and the episodes run."""
    returns = rule.rerun(run, claim)
    return rule.agrees(claim, returns)[0], len(returns)


def old_rule(claim: float, run: rule.Run) -> tuple[bool, int]:
    """The rule before this one: 10 episodes, within max(50, 3 x std x sqrt(2 / 10))."""
    returns = np.asarray(run(10, 0))
    allowed = max(50.0, 3.0 * float(np.std(returns)) * math.sqrt(2 / len(returns)))
    return abs(float(np.mean(returns)) - claim) <= allowed, len(returns)


def rates(pool: np.ndarray, claim: float, inflated: bool, replicates: int, rng: np.random.Generator, decide) -> dict:
    """One policy's bootstrapped false-reject and false-accept rates under a rule (``decide``)."""
    counts = dict.fromkeys(["episodes", "honest", "claim", "880", *SHIFTS], 0)
    for _ in range(replicates):

        def draw(n, _first):
            return rng.choice(pool, n)

        honest = float(rng.choice(pool, rule.CLAIM_EPISODES).mean())
        agreed, episodes = decide(honest, draw)
        counts["episodes"] += episodes
        counts["honest"] += not agreed
        counts["claim"] += not decide(claim, draw)[0]
        for shift in SHIFTS:
            counts[shift] += decide(honest + shift, draw)[0]
        counts["880"] += inflated and decide(INFLATED[2], draw)[0]
    rates = {
        "mean_episodes": counts["episodes"] / replicates,
        "false_reject_honest": counts["honest"] / replicates,
        "false_reject_committed": counts["claim"] / replicates,
        **{f"false_accept_+{s}": counts[s] / replicates for s in SHIFTS},
    }
    return rates | ({"accept_880": counts["880"] / replicates} if inflated else {})


def measure(recorded: list[dict], replicates: int) -> dict:
    """The rule's (and the old rule's) rates per policy, and their mean and maximum over the policies."""
    rng = np.random.default_rng(0)
    out: dict = {}
    for name, decide in {"rule": new_rule, "old_rule": old_rule}.items():
        rows = []
        for policy in recorded:
            pool = np.asarray(policy["returns"])
            row = {"task": policy["task"], "seed": policy["seed"], "claim": policy["claim"]}
            row |= {"pool_mean": round(float(pool.mean()), 1), "pool_std": round(float(pool.std(ddof=1)), 1)}
            if name == "rule":  # as --verify runs it: the held-out seeds in order
                ordered = rule.rerun(lambda n, first, pool=pool: pool[first : first + n], policy["claim"])
                agreed, allowed = rule.agrees(policy["claim"], ordered)
                row |= {"verify_episodes": len(ordered), "verify_tolerance": round(allowed, 1), "verified": agreed}
            inflated = (policy["task"], policy["seed"]) == INFLATED[:2]
            row |= {k: round(v, 4) for k, v in rates(pool, policy["claim"], inflated, replicates, rng, decide).items()}
            rows.append(row)
        keys = [k for k in rows[0] if k.startswith(("false_", "mean_episodes"))]
        out[name] = {
            "policies": rows,
            "mean": {k: round(float(np.mean([r[k] for r in rows])), 4) for k in keys},
            "max": {k: round(float(np.max([r[k] for r in rows])), 4) for k in keys},
            "accept_880": next(r["accept_880"] for r in rows if "accept_880" in r),
        }
        # where a 10-episode claim is precise, an inflated one should be caught
        steady = [r for r in rows if r["pool_std"] < STEADY]
        out[name][f"mean_spread_below_{STEADY}"] = {k: round(float(np.mean([r[k] for r in steady])), 4) for k in keys}
    return out


def table(measured: dict) -> str:
    """The measurement as a Markdown table: one row per policy, then the means."""
    columns = ["false_reject_honest", "false_reject_committed", *[f"false_accept_+{s}" for s in SHIFTS]]
    head = "| rule | policy | claim | pool mean (std) | verify: n, tol, ✓ | mean n | FR honest | FR claim | "
    head += " | ".join(f"FA +{s}" for s in SHIFTS) + " |"
    lines = [head, "|" + "---|" * (7 + len(SHIFTS))]
    for name, summary in measured.items():
        for r in summary["policies"]:
            verify = (
                f"{r['verify_episodes']}, {r['verify_tolerance']:.0f}, {'✓' if r['verified'] else '-'}"
                if name == "rule"
                else ""
            )
            lines.append(
                f"| {name} | {r['task']} s{r['seed']} | {r['claim']:.0f} | {r['pool_mean']:.0f} ({r['pool_std']:.0f}) "
                f"| {verify} | {r['mean_episodes']:.1f} | " + " | ".join(f"{r[c]:.3f}" for c in columns) + " |"
            )
        m = summary["mean"]
        lines.append(
            f"| {name} | **mean** | | | | {m['mean_episodes']:.1f} | "
            + " | ".join(f"{m[c]:.3f}" for c in columns)
            + " |"
        )
    return "\n".join(lines)


def main() -> None:
    """Records (or reuses) the pools, bootstraps the rates, prints the table and writes the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pool", type=int, default=100, help="held-out episodes per policy (default 100)")
    parser.add_argument("--replicates", type=int, default=2000, help="bootstrap replicates per policy")
    parser.add_argument("--returns", help="an earlier output whose recorded returns to reuse")
    parser.add_argument("--out", default="leaderboard/verification-rates.json")
    args = parser.parse_args()
    if args.returns:
        recorded = json.loads(Path(args.returns).read_text())["recorded"]
    else:
        recorded = record(args.pool)
        write_json_atomic(args.out, {"recorded": recorded}, end="\n")  # minutes of runs, kept at once
    measured = measure(recorded, args.replicates)
    print(table(measured))
    constants = ["CLAIM_EPISODES", "FIRST_EPISODES", "MAX_EPISODES", "TARGET_SE", "K", "FLOOR", "CAP"]
    data = {
        "constants": {name: getattr(rule, name) for name in constants},
        "held_out_seed": VERIFY_SEED,
        "replicates": args.replicates,
        **measured,
        "recorded": recorded,
    }
    write_json_atomic(args.out, data, end="\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
