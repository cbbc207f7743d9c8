"""Maintainers: collect kpbench's standard datasets and write their catalogue entries.

    .venv/bin/python scripts/build_standard_datasets.py --out /some/dir [--only NAME ...]

Collects each dataset into --out (about 20 s a black dataset and 30 s a textured one on 2 cores),
then rewrites kpbench/datasets/catalogue.json with each file's sha256, size and state digest,
keeping the URLs already listed. Upload the files, add their URLs, commit the catalogue.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from kpbench import datasets
from kpbench.datasets import catalogue

# The mix: half random-action rollouts from dm_control's random initial states (the dynamics a
# learning agent starts from: flailing, falling, lying), half random poses within the joint
# limits (the configurations of gaits that no untrained agent reaches). See docs/datasets.md.
STANDARD = {
    "cheetah-black-10k-v0": "cheetah-joints",
    "walker-black-10k-v0": "walker-joints",
    "cheetah-textured-10k-v0": "cheetah-joints-textured",
    "walker-textured-10k-v0": "walker-joints-textured",
}
PLAN = dict(frames=10000, sources=("random", "pose"), seed=0, episode_steps=250, shards=2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path, help="folder for the collected files")
    parser.add_argument("--only", nargs="+", choices=list(STANDARD), help="just these datasets")
    args = parser.parse_args()
    old = json.loads(catalogue.CATALOGUE.read_text())["datasets"]
    urls = {entry["name"]: entry.get("urls", []) for entry in old}
    entries = {entry["name"]: entry for entry in old}
    for name, task in STANDARD.items():
        if args.only and name not in args.only:
            continue
        path = args.out / f"{name}.h5"
        if not path.exists():
            datasets.collect(datasets.Plan(task, **PLAN), path)
        entry = datasets.publish(path, tuple(urls.get(name, [])))
        background = "a texture per episode from the 100-texture training pool" if "textured" in task else "black"
        entry["description"] = (
            f"10k frames of {task}, background {background}: half random-action rollouts, half random "
            "poses (docs/datasets.md)"
        )
        entries[name] = entry
        print(f"{name}: {entry['size'] / 1e6:.1f} MB, sha256 {entry['sha256']}")
    ordered = [entries[name] for name in STANDARD if name in entries]
    catalogue.CATALOGUE.write_text(json.dumps({"datasets": ordered}, indent=2) + "\n")
    print(f"wrote {catalogue.CATALOGUE}")


if __name__ == "__main__":
    main()
