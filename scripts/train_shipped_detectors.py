"""Maintainers: train kpbench's shipped learned-kp detectors and install them in the package.

    .venv/bin/python scripts/train_shipped_detectors.py --runs runs/shipped [--only NAME ...] [--parallel 2]
    .venv/bin/python scripts/train_shipped_detectors.py --runs runs/shipped --cards-only

Run it from the repository's folder. Each detector is trained by the ordinary `kpbench detector
train` command (recorded in its card), on its standard dataset, then copied into
kpbench/observations/shipped/NAME-vVERSION/ and listed in that folder's manifest.json under its
sha256 (earlier versions' folders stay, so their tasks keep loading). Its card's quality report
is then computed afresh (as `kpbench detector eval` does) on its dataset's test split and on the
frames of SPLITS. The black detectors come first: the textured ones are distilled from them.
Shipping new weights means a new task version: raise VERSION, and add the `WeightsPin` lines the
script prints to `kpbench.registry.WEIGHTS`.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

SHIPPED = Path(__file__).resolve().parents[1] / "kpbench" / "observations" / "shipped"
VERSION = 2  # the learned-kp task version the recipes below produced
# name -> (dataset, extra options). v1 (issue 12): every detector trains on the v1 datasets, which
# add the reference policies' frames; the black ones fine-tune their earlier weights with the
# rotation-equivariance loss and the separation and concentration priors (a running cheetah flips,
# a walker tumbles); the textured ones start from their robot's black detector and are distilled
# from it: on each textured frame, the black detector's keypoints on the black re-render of the
# same physics state, with the decoder redrawing that black render (no keypoint labels; the
# background never needs explaining). Each training takes under 45 minutes alone on 2 cores.
PRIORS = ["--equivariance", "1", "--separation", "0.01", "--concentration", "0.01"]


def _distilled(black: str, steps: int) -> list[str]:
    """A textured detector's options: it starts from its robot's black detector and learns that
    detector's keypoints (also rotated: equivariance anchored on the teacher) on textured frames."""
    teacher = f"kpbench/observations/shipped/{black}-v{VERSION}"
    recipe = ["--distill", "1", "--target", "black", "--equivariance", "1"]
    return ["--init", teacher, "--teacher", teacher, *recipe, "--steps", str(steps), "--lr", "5e-4"]


DETECTORS = {
    "cheetah-black": (
        "cheetah-black-30k-v1",
        ["--init", "kpbench/observations/shipped/cheetah-black-v0", "--steps", "4000", "--lr", "5e-4", *PRIORS],
    ),
    "walker-black": (
        "walker-black-30k-v1",
        ["--init", "kpbench/observations/shipped/walker-black-v1", "--steps", "4000", "--lr", "5e-4", *PRIORS],
    ),
    "cheetah-textured": ("cheetah-textured-30k-v2", _distilled("cheetah-black", 8000)),
    "walker-textured": ("walker-textured-30k-v1", _distilled("walker-black", 9000)),
}
# The frames each detector is scored on beside its dataset's test split (kpbench detector eval
# --split): its background's policy split, and for the textured ones the held-out textures and
# dm_control's default background, each as random/pose frames and as a policy split.
SPLITS = {
    "black": {"policy": "{d}-black-policy-8k-v1"},
    "textured": {
        "policy": "{d}-textured-policy-8k-v1",
        "held-out textures": "{d}-textured-heldout-4k-v1",
        "held-out textures, policy": "{d}-textured-heldout-policy-8k-v1",
        "default": "{d}-default-4k-v1",
        "default, policy": "{d}-default-policy-8k-v1",
    },
}
COMMON = ["--lr-schedule", "cosine", "--seed", "0", "--eval-every", "1000"]


def train(name: str, runs: Path, threads: int) -> Path:
    """Trains detector ``name`` into ``runs`` and installs it; returns its shipped folder."""
    from kpbench.observations import weights

    dataset, extra = DETECTORS[name]
    out = runs / name
    command = ["kpbench", "detector", "train", "--dataset", dataset, "--out", str(out), *COMMON, *extra]
    log = runs / f"{name}.log"
    with open(log, "w") as handle:
        executable = [str(Path(sys.executable).with_name("kpbench")), *command[1:], "--threads", str(threads)]
        subprocess.run(executable, stdout=handle, stderr=subprocess.STDOUT, check=True)
    target = SHIPPED / f"{name}-v{VERSION}"
    target.mkdir(parents=True, exist_ok=True)
    for file in (weights.WEIGHTS, weights.CONFIG):
        shutil.copyfile(out / file, target / file)
    weights.add_to_manifest(target)
    return target


def write_card(name: str) -> None:
    """The card's quality report, computed afresh: the dataset's test split and every frames of
    ``SPLITS`` (each also cross-fitted), as ``kpbench detector eval`` reports them."""
    from kpbench import datasets, software
    from kpbench.datasets.reader import KeypointFrames
    from kpbench.detector import evaluate
    from kpbench.fileio import write_json_atomic
    from kpbench.observations import weights

    folder = SHIPPED / f"{name}-v{VERSION}"
    detector, card = weights.load(folder)
    domain, background = name.split("-", 1)
    splits = {
        split: datasets.get(dataset.format(d=domain), generate=True) for split, dataset in SPLITS[background].items()
    }
    dataset = datasets.get(DETECTORS[name][0], generate=True)
    report = evaluate.quality(detector, dataset, splits)
    card.pop("quality_on_heldout_textures", None)  # v0 cards; now under quality_by_split
    names = KeypointFrames(dataset, "train").info()["keypoint_names"]
    card["keypoint_names"] = names  # the order of every per-keypoint list in the reports
    card["quality"] = report.pop("test")
    card["quality_by_split"] = report
    card["software"] = software.versions()  # what the quality above was computed with
    card["license"] = "Apache-2.0"  # the shipped weights are released under kpbench's license (LICENSE)
    write_json_atomic(folder / weights.CONFIG, card)
    print(f"{name}:\n{evaluate.table({'test': card['quality'], **report}, names)}")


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
        write_card(name)
    from kpbench.observations.weights import weights_sha256

    print("declarations for kpbench.registry.WEIGHTS:")
    for name in DETECTORS:
        folder = SHIPPED / f"{name}-v{VERSION}"
        if folder.exists():
            domain, family = name.split("-", 1)
            print(f'    WeightsPin({VERSION}, "{domain}", "{family}", "{weights_sha256(folder)}", "WHY"),')


if __name__ == "__main__":
    main()
