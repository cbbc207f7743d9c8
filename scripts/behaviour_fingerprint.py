"""Fingerprints of everything a refactoring must leave unchanged, as one JSON: every registered
id's observations, rewards and true keypoints over a seeded rollout (single env and vector env),
a small dataset collection's arrays, and reference policies' evaluation returns.

    python scripts/behaviour_fingerprint.py --out before.json      # on the old tree
    python scripts/behaviour_fingerprint.py --compare before.json  # on the new tree: exit 1 on a change

Frames come from this machine's GL driver: compare fingerprints made on one machine.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

STEPS = 40
POLICIES = ("cheetah-learned-kp-v2-seed0.onnx", "walker-joints-v0-seed0.onnx", "walker-learned-kp-v1-seed0.onnx")


def _rollout(env, seed: int) -> str:
    digest = hashlib.sha256()
    rng = np.random.default_rng(seed)
    observation, info = env.reset(seed=seed)
    for step in range(STEPS + 1):
        digest.update(np.ascontiguousarray(observation).tobytes())
        digest.update(np.ascontiguousarray(info["keypoints_2d"]).tobytes())
        digest.update(np.ascontiguousarray(info["state"]).tobytes())
        if step == STEPS:
            break
        observation, reward, *_, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        digest.update(np.float64(reward).tobytes())
    return digest.hexdigest()


def observations() -> dict:
    import kpbench

    out = {}
    for task_id in kpbench.list_tasks(all_versions=True):
        env = kpbench.make(task_id)
        out[task_id] = {"shape": list(env.observation_space.shape), "rollout": _rollout(env, 7)}
        env.close()
    for task_id, kwargs in (
        ("cheetah-learned-kp", {"include_confidence": True}),
        ("walker-learned-kp-textured", {"include_confidence": True}),
    ):
        env = kpbench.make(task_id, **kwargs)
        out[f"{task_id} {sorted(kwargs)}"] = {"shape": list(env.observation_space.shape), "rollout": _rollout(env, 7)}
        env.close()
    return out


def vector_observations() -> dict:
    import kpbench

    out = {}
    for task_id in ("cheetah-learned-kp", "walker-learned-kp-textured", "walker-pixels", "cheetah-joints"):
        for vectorization in ("sync", "async"):
            envs = kpbench.make_vec(task_id, 3, vectorization, autoreset_mode="same_step")
            digest = hashlib.sha256()
            rng = np.random.default_rng(1)
            observation, _ = envs.reset(seed=11)
            for _ in range(STEPS):
                digest.update(np.ascontiguousarray(observation).tobytes())
                observation, reward, *_ = envs.step(rng.uniform(-1, 1, envs.action_space.shape))
                digest.update(np.asarray(reward, np.float64).tobytes())
            envs.close()
            out[f"{task_id} {vectorization}"] = digest.hexdigest()
    return out


def dataset() -> dict:
    import h5py

    from kpbench import datasets

    policy = Path("baselines/policies/walker-joints-v0-seed0.onnx")
    plan = datasets.Plan(
        "walker-joints-textured", 240, ("random", "pose", f"policy:{policy}"), seed=3, episode_steps=40, shards=2
    )
    with tempfile.TemporaryDirectory() as folder:
        path = datasets.collect(plan, Path(folder) / "fingerprint.h5", progress=False)
        out = {}
        with h5py.File(path, "r") as file:
            for name in sorted(file):
                out[name] = hashlib.sha256(np.ascontiguousarray(file[name][()]).tobytes()).hexdigest()
            out["state_sha256 attribute"] = str(file.attrs.get("state_sha256"))
    return out


def returns() -> dict:
    from kpbench.evaluation import evaluate_onnx

    out = {}
    for name in POLICIES:
        task_id = name.rsplit("-seed", 1)[0]
        report = evaluate_onnx(task_id, f"baselines/policies/{name}", episodes=2, seed=0)
        out[name] = report["returns"]
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", help="write the fingerprint here")
    parser.add_argument("--compare", help="compare with this fingerprint; exit 1 on any difference")
    args = parser.parse_args()
    fingerprint = {
        "observations": observations(),
        "vector": vector_observations(),
        "dataset": dataset(),
        "returns": returns(),
    }
    if args.out:
        Path(args.out).write_text(json.dumps(fingerprint, indent=1, sort_keys=True))
    if args.compare:
        before = json.loads(Path(args.compare).read_text())
        changed = [
            f"{part} {key}: {before[part].get(key)} -> {value}"
            for part in fingerprint
            for key, value in fingerprint[part].items()
            if before.get(part, {}).get(key) != value
        ]
        missing = [f"{part} {key}" for part in before for key in before[part] if key not in fingerprint.get(part, {})]
        for line in changed + [f"missing: {m}" for m in missing]:
            print(line)
        counts = {part: len(values) for part, values in fingerprint.items()}
        print(f"{'CHANGED' if changed or missing else 'identical'}: {counts}")
        return 1 if changed or missing else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
