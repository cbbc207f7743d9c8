"""Maintainers: collect kpbench's standard datasets and write their catalogue entries.

    .venv/bin/python scripts/build_standard_datasets.py --out /some/dir [--only NAME ...]

Run it from the repository's folder: the v1 datasets' policy sources are its baselines/policies.
Collects each dataset into --out (about 20 s a black 10k dataset and 30 s a textured one on 2 cores),
then rewrites kpbench/datasets/catalogue.json with each file's sha256, size and state digest,
keeping the URLs already listed (``--url-base URL`` adds ``URL/NAME.h5``). To publish:
``kpbench data publish /some/dir/*.h5 --out site --url-base URL``, upload ``site/``, run this again with
``--url-base URL`` (the files are kept in --out: nothing is collected twice), commit the catalogue.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from kpbench import datasets
from kpbench.datasets import catalogue
from kpbench.fileio import write_json_atomic

# v0, the mix: half random-action rollouts from dm_control's random initial states (the dynamics a
# learning agent starts from: flailing, falling, lying), half random poses within the joint
# limits (the configurations of gaits that no untrained agent reaches). See docs/datasets.md.
V0 = dict(frames=10000, sources=("random", "pose"), seed=0, episode_steps=250, shards=2)


def _policy(domain: str, seed: int, noise: float, at: str = "") -> str:
    return f"policy:baselines/policies/{domain}-joints-v0-seed{seed}{at}.onnx@{noise:g}"


def _v1_train(domain: str, flips: bool = False) -> dict:
    """v1 adds the frames policies see: the reference joints policies of seeds 0-2 (final, one
    acting deterministically as it is evaluated) and of seed 0 at 300k steps, with action noise.
    ``flips``: poses at any pitch too. Running cheetahs flip over; on black, the equivariance loss
    taught the detector every orientation, but a textured one distilled from it did not learn
    upside-down cheetahs from upright frames (see the README's detector section)."""
    policies = (
        _policy(domain, 0, 0.3),
        _policy(domain, 1, 0),
        _policy(domain, 2, 0.3),
        _policy(domain, 0, 0.3, "-300k"),
    )
    poses = ("pose", "pose:full-pitch") if flips else ("pose",)
    return dict(frames=30000, sources=("random", *poses, *policies), seed=0, episode_steps=250, shards=2)


def _v1_policy_split(domain: str) -> dict:
    """The policy split: seeds 3 and 4, never in a training set; final and at 300k steps,
    deterministic and with noise; 500-step episodes, long enough to walk or run after getting up."""
    policies = (
        _policy(domain, 3, 0),
        _policy(domain, 4, 0.3),
        _policy(domain, 4, 0.3, "-300k"),
        _policy(domain, 4, 0, "-300k"),
    )
    return dict(frames=8000, sources=policies, seed=100, episode_steps=500, shards=2)


def _v1_frames(domain: str) -> dict:
    return dict(frames=4000, sources=("random", "pose"), seed=100, episode_steps=250, shards=2)


def _held_actions(domain: str) -> dict:
    """Frames of random actions each held for 5-20 steps: falls, splits and limbs at their limits,
    the poses neither random actions drawn afresh each step nor the policies produce (issue 31).
    Seed 300, in no other dataset."""
    return dict(frames=4000, sources=("held",), seed=300, episode_steps=250, shards=2)


# name -> (task, plan, what it is for)
STANDARD = {
    "cheetah-black-10k-v0": ("cheetah-joints", V0, "detector training (v0)"),
    "walker-black-10k-v0": ("walker-joints", V0, "detector training (v0)"),
    "cheetah-textured-10k-v0": ("cheetah-joints-textured", V0, "detector training (v0)"),
    "walker-textured-10k-v0": ("walker-joints-textured", V0, "detector training (v0)"),
}
for _domain in ("cheetah", "walker"):
    STANDARD.update(
        {
            f"{_domain}-black-30k-v1": (f"{_domain}-joints", _v1_train(_domain), "detector training"),
            f"{_domain}-textured-30k-v1": (f"{_domain}-joints-textured", _v1_train(_domain), "detector training"),
            f"{_domain}-black-policy-8k-v1": (f"{_domain}-joints", _v1_policy_split(_domain), "the policy split"),
            f"{_domain}-textured-policy-8k-v1": (
                f"{_domain}-joints-textured",
                _v1_policy_split(_domain),
                "the policy split, training textures",
            ),
            f"{_domain}-textured-heldout-4k-v1": (
                f"{_domain}-joints-textured-heldout",
                _v1_frames(_domain),
                "the 20 held-out textures",
            ),
            f"{_domain}-textured-heldout-policy-8k-v1": (
                f"{_domain}-joints-textured-heldout",
                _v1_policy_split(_domain),
                "the policy split on the 20 held-out textures",
            ),
            f"{_domain}-black-held-4k-v1": (
                f"{_domain}-joints",
                _held_actions(_domain),
                "the held-actions split (falls and unusual poses)",
            ),
            **{
                f"{_domain}-{background}-held-4k-v1": (
                    f"{_domain}-joints-{background}",
                    _held_actions(_domain),
                    f"the held-actions split on {where}",
                )
                for background, where in (
                    ("textured", "the training textures"),
                    ("textured-heldout", "the 20 held-out textures"),
                    ("default", "dm_control's default background"),
                )
            },
            f"{_domain}-default-4k-v1": (
                f"{_domain}-joints-default",
                _v1_frames(_domain),
                "dm_control's default background",
            ),
            f"{_domain}-default-policy-8k-v1": (
                f"{_domain}-joints-default",
                _v1_policy_split(_domain),
                "the policy split on dm_control's default background",
            ),
        }
    )
# v2: v1 and poses at any pitch (see _v1_train), for the textured cheetah detector.
STANDARD["cheetah-textured-30k-v2"] = ("cheetah-joints-textured", _v1_train("cheetah", flips=True), "detector training")

# Offline RL: whole 1000-step episodes (1001 frames) at three policy qualities, D4RL-style:
# uniform random actions; the seed-0 joints policy at 300k of its 1M steps; the same policy at
# 1M. Both policies act with action noise of std 0.1, so that the data covers a little more than
# the policy's own path. 50 episodes (50k steps) each: what fits a sitting on 2 cores.
OFFLINE_EPISODES = 50
OFFLINE_QUALITIES = {
    "random": ("random",),
    "medium": ("policy:baselines/policies/{domain}-joints-v0-seed0-300k.onnx@0.1",),
    "expert": ("policy:baselines/policies/{domain}-joints-v0-seed0.onnx@0.1",),
}
for _domain in ("cheetah", "walker"):
    for _background in ("black", "textured"):
        for _quality, _sources in OFFLINE_QUALITIES.items():
            STANDARD[f"{_domain}-{_background}-offline-{_quality}-{OFFLINE_EPISODES}k-v0"] = (
                f"{_domain}-joints" + ("" if _background == "black" else f"-{_background}"),
                dict(
                    frames=OFFLINE_EPISODES * 1001,
                    sources=tuple(source.format(domain=_domain) for source in _sources),
                    seed=200,
                    episode_steps=1001,
                    shards=2,
                ),
                f"offline RL ({_quality} policy, whole episodes)",
            )


def _description(name: str, task: str, plan: dict, purpose: str) -> str:
    kinds = sorted({s.split(":")[0] for s in plan["sources"]}, key=["random", "held", "pose", "policy"].index)
    return f"{plan['frames']:,} frames of {task} ({', '.join(kinds)}) for {purpose} (docs/datasets.md)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path, help="folder for the collected files")
    parser.add_argument("--only", nargs="+", choices=list(STANDARD), help="just these datasets")
    parser.add_argument(
        "--url-base", help="the host folder the files are served from: adds URL/NAME.h5 to each entry's URLs"
    )
    args = parser.parse_args()
    old = json.loads(catalogue.CATALOGUE.read_text())["datasets"]
    urls = {entry["name"]: entry.get("urls", []) for entry in old}
    entries = {entry["name"]: entry for entry in old}
    for name, (task, plan, purpose) in STANDARD.items():
        if args.only and name not in args.only:
            continue
        path = args.out / f"{name}.h5"
        if not path.exists():
            datasets.collect(datasets.Plan(task, **plan), path)
        listed = list(urls.get(name, []))
        if args.url_base and f"{args.url_base.rstrip('/')}/{name}.h5" not in listed:
            listed.append(f"{args.url_base.rstrip('/')}/{name}.h5")
        entry = datasets.publish(path, tuple(listed))
        entry["description"] = _description(name, task, plan, purpose)
        entries[name] = entry
        print(f"{name}: {entry['size'] / 1e6:.1f} MB, sha256 {entry['sha256']}")
    ordered = [entries[name] for name in STANDARD if name in entries]
    write_json_atomic(catalogue.CATALOGUE, {"datasets": ordered}, end="\n")
    print(f"wrote {catalogue.CATALOGUE}")


if __name__ == "__main__":
    main()
