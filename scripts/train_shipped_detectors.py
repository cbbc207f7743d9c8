"""Maintainers: train kpbench's shipped learned-kp detectors and install them in the package.

    .venv/bin/python scripts/train_shipped_detectors.py --runs runs/shipped [--only NAME ...] [--parallel 2]
    .venv/bin/python scripts/train_shipped_detectors.py --runs runs/shipped --cards-only

Each detector is trained by the ordinary `kpbench detector train` command (recorded in its card),
on its standard dataset, then copied into kpbench/detector/shipped/NAME/. Its card's quality report
is then computed afresh (as `kpbench detector eval` does), and for textured detectors also on
frames of the held-out textures. The script prints the sha256 pins for `registry.VERSIONS`:
shipping new weights means declaring a new task version.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

SHIPPED = Path(__file__).resolve().parents[1] / "kpbench" / "detector" / "shipped"
# name -> (dataset, extra options). Textured backgrounds need the conditional decoder: keypoints
# alone cannot redraw a random texture. The walker tumbles through every orientation, so its
# detectors add the rotation-equivariance loss (see kpbench.detector.train); on black, the
# separation and concentration priors keep its keypoints from huddling at the hip (v1 of
# walker-learned-kp). Budgets keep each training within 30 minutes on a 2-core machine.
DETECTORS = {
    "cheetah-black": ("cheetah-black-10k-v0", ["--steps", "12000"]),
    "walker-black": (
        "walker-black-10k-v0",
        [
            "--steps",
            "2000",
            "--eval-every",
            "500",
            "--equivariance",
            "1",
            "--separation",
            "0.01",
            "--concentration",
            "0.01",
        ],
    ),
    "cheetah-textured": ("cheetah-textured-10k-v0", ["--steps", "4000", "--conditional"]),
    "walker-textured": ("walker-textured-10k-v0", ["--steps", "4000", "--conditional", "--equivariance", "1"]),
}
COMMON = ["--lr", "1e-3", "--lr-schedule", "cosine", "--seed", "0", "--eval-every", "1000"]


def train(name: str, runs: Path, threads: int) -> Path:
    dataset, extra = DETECTORS[name]
    out = runs / name
    command = ["kpbench", "detector", "train", "--dataset", dataset, "--out", str(out), *COMMON, *extra]
    log = runs / f"{name}.log"
    with open(log, "w") as handle:
        executable = [str(Path(sys.executable).with_name("kpbench")), *command[1:], "--threads", str(threads)]
        subprocess.run(executable, stdout=handle, stderr=subprocess.STDOUT, check=True)
    target = SHIPPED / name
    keep_pinned_weights(name)
    target.mkdir(parents=True, exist_ok=True)
    for file in ("detector.safetensors", "detector.json"):
        shutil.copyfile(out / file, target / file)
    return target


def keep_pinned_weights(name: str) -> None:
    """Moves the installed weights aside to NAME-vN, N the newest task version pinning them, so
    that version's tasks keep loading them (``provider.shipped_detector`` looks there)."""
    from kpbench import registry
    from kpbench.detector.provider import WEIGHTS_FILE, weights_sha256

    target = SHIPPED / name
    if not (target / WEIGHTS_FILE).is_file():
        return
    digest = weights_sha256(target)
    pinned = [task.version for task in registry.REGISTRY.values() if task.detector == digest]
    if pinned and not (SHIPPED / f"{name}-v{max(pinned)}").exists():
        shutil.move(target, SHIPPED / f"{name}-v{max(pinned)}")


def heldout_frames(domain: str, runs: Path) -> Path:
    """Frames on textures no textured detector saw (collected here: 2,000 frames, about 10 s)."""
    from kpbench import datasets

    path = runs / f"{domain}-textured-heldout-2k.h5"
    if not path.exists():
        plan = datasets.Plan(f"{domain}-joints-textured-heldout", 2000, ("random", "pose"), seed=1, episode_steps=250)
        datasets.collect(plan, path)
    return path


def write_card(name: str, runs: Path) -> None:
    """The card's quality report, computed afresh; textured detectors also on held-out textures."""
    from kpbench import software
    from kpbench.datasets import resolve, schema
    from kpbench.detector import evaluate, weights
    from kpbench.fileio import atomic_path

    folder = SHIPPED / name
    detector, card = weights.load(folder)
    dataset = resolve(DETECTORS[name][0])
    train_split = evaluate.Split.load(dataset, "train")
    card["quality"] = evaluate.evaluate(detector, train_split, evaluate.Split.load(dataset, "test"))
    if name.endswith("textured"):
        heldout = heldout_frames(name.split("-")[0], runs)
        report = evaluate.evaluate(detector, train_split, evaluate.Split.load(heldout, "all"))
        card["quality_on_heldout_textures"] = {"dataset_sha256": schema.file_sha256(heldout), **report}
    card["software"] = software.versions()  # what the quality above was computed with
    with atomic_path(folder / "detector.json") as temporary:
        temporary.write_text(json.dumps(card, indent=2))
    print(f"{name}: error % of width {card['quality']['error_pct_of_width']}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, required=True, help="folder for the training runs and logs")
    parser.add_argument("--only", nargs="+", choices=list(DETECTORS))
    parser.add_argument("--parallel", type=int, default=1, help="trainings at once (threads split between them)")
    parser.add_argument("--cards-only", action="store_true", help="only recompute the installed detectors' cards")
    args = parser.parse_args()
    args.runs.mkdir(parents=True, exist_ok=True)
    names = args.only or list(DETECTORS)
    if not args.cards_only:
        threads = max(1, 2 // args.parallel)
        with ThreadPoolExecutor(args.parallel) as pool:
            for target in pool.map(lambda name: train(name, args.runs, threads), names):
                print(f"installed {target}")
    for name in names:
        write_card(name, args.runs)
    from kpbench.detector.provider import weights_sha256

    print("pins for registry.VERSIONS:")
    for name in DETECTORS:
        if (SHIPPED / name).exists():
            print(f'    "{name}": "{weights_sha256(SHIPPED / name)}",')


if __name__ == "__main__":
    main()
