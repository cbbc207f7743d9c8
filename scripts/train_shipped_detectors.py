"""Maintainers: train kpbench's shipped learned-kp detectors and install them in the package.

    .venv/bin/python scripts/train_shipped_detectors.py --runs runs/shipped [--only NAME ...] [--parallel 2]
    .venv/bin/python scripts/train_shipped_detectors.py --runs runs/shipped --cards-only
    .venv/bin/python scripts/train_shipped_detectors.py --runs runs/shipped --candidates [--trained] [--no-cards]

Run it from the repository's folder. Each detector is trained by the ordinary `kpbench detector
train` command (recorded in its card), on its standard dataset, then copied into
kpbench/observations/shipped/NAME-vVERSION/ and listed in that folder's manifest.json under its
sha256 (earlier versions' folders stay, so their tasks keep loading). Its card's quality report
is then computed afresh (as `kpbench detector eval` does) on its dataset's test split and on the
frames of SPLITS. The black detectors come first: the textured ones are distilled from them.
Shipping new weights means a new task version: raise VERSION, and add the `WeightsPin` lines the
script prints to `kpbench.registry.WEIGHTS`.

``--candidates`` installs into baselines/detectors/NAME-vVERSION/ instead, outside the package and
its manifest: weights that are trained and scored but not yet a task version (every shipped file
is pinned by a task). ``--trained`` installs the runs already in --runs instead of training them.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]
SHIPPED = REPOSITORY / "kpbench" / "observations" / "shipped"
CANDIDATES = REPOSITORY / "baselines" / "detectors"
VERSION = 3  # the learned-kp task version the recipes below produced
# name -> (dataset, extra options). v3 (issue 31): a keypoint on every limb. The black detectors
# fine-tune their v2 weights with the silhouette priors added to v2's (kpbench.detector.silhouette:
# every body pixel of the black frame within COVERAGE_RADIUS of some keypoint, no keypoint off the
# body; no keypoint labels); the textured ones start from their v2 weights and are distilled from
# the new black detector, the silhouettes read from the black re-render of each frame's state.
# (v2: the black ones fine-tuned v0/v1 with equivariance and the separation and concentration
# priors for 4,000 steps; the textured ones distilled from them for 8,000-9,000 steps.) Each
# training takes under 45 minutes alone on 2 cores.
PRIORS = ["--equivariance", "1", "--separation", "0.01", "--concentration", "0.01"]
SILHOUETTE = ["--coverage", "1", "--on-body", "1", "--coverage-radius", "0.1"]


def _distilled(black: str, steps: int) -> list[str]:
    """A textured detector's options: it starts from its own previous weights and learns its
    robot's new black detector's keypoints (also rotated: equivariance anchored on the teacher) on
    textured frames, with the silhouette priors."""
    teacher = f"{{installed}}/{black}-v{VERSION}"  # where this run installs the black one
    textured = black.replace("black", "textured")
    recipe = ["--distill", "1", "--target", "black", "--equivariance", "1", *SILHOUETTE]
    init = f"kpbench/observations/shipped/{textured}-v{VERSION - 1}"
    return ["--init", init, "--teacher", teacher, *recipe, "--steps", str(steps), "--lr", "5e-4"]


def _black(robot: str, steps: int) -> list[str]:
    init = f"kpbench/observations/shipped/{robot}-black-v{VERSION - 1}"
    return ["--init", init, "--steps", str(steps), "--lr", "5e-4", *PRIORS, *SILHOUETTE]


DETECTORS = {
    "cheetah-black": ("cheetah-black-30k-v1", _black("cheetah", 3000)),
    "walker-black": ("walker-black-30k-v1", _black("walker", 3000)),
    "cheetah-textured": ("cheetah-textured-30k-v2", _distilled("cheetah-black", 2500)),
    "walker-textured": ("walker-textured-30k-v1", _distilled("walker-black", 2500)),
}
# The frames each detector is scored on beside its dataset's test split (kpbench detector eval
# --split): its background's policy split and frames of held random actions, and for the textured
# ones the held-out textures and dm_control's default background, each as random/pose frames, as
# a policy split and as held actions.
SPLITS = {
    "black": {"policy": "{d}-black-policy-8k-v1", "held actions": "{d}-black-held-4k-v1"},
    "textured": {
        "policy": "{d}-textured-policy-8k-v1",
        "held-out textures": "{d}-textured-heldout-4k-v1",
        "held-out textures, policy": "{d}-textured-heldout-policy-8k-v1",
        "default": "{d}-default-4k-v1",
        "default, policy": "{d}-default-policy-8k-v1",
        "held actions": "{d}-textured-held-4k-v1",
        "held-out textures, held actions": "{d}-textured-heldout-held-4k-v1",
        "default, held actions": "{d}-default-held-4k-v1",
    },
}
COMMON = ["--lr-schedule", "cosine", "--seed", "0", "--eval-every", "1000"]


# A second phase, where one is listed: trained on from the first phase's run with these options.
# The first phases left walker's right knee at 5.01% of the width from its nearest keypoint on the
# policy split, and cheetah's front hip at 6.18 and back toe at 5.12; a tighter radius, weighted
# more, pulls keypoints onto them.
TIGHTER = ["--steps", "1000", "--lr", "3e-4", *PRIORS, "--coverage", "2", "--on-body", "1", "--coverage-radius", "0.08"]
SECOND_PHASE = {"walker-black": TIGHTER, "cheetah-black": TIGHTER}


def _run(command: list[str], log: Path, threads: int) -> None:
    with open(log, "w") as handle:
        executable = [str(Path(sys.executable).with_name("kpbench")), *command[1:], "--threads", str(threads)]
        subprocess.run(executable, stdout=handle, stderr=subprocess.STDOUT, check=True)


def _portable(training: dict, runs: Path) -> dict:
    """A card's training record naming the run folders as a clone's runs/shipped/ would (no
    machine's path)."""
    if runs.is_absolute():
        training["command"] = training.get("command", "").replace(f"{runs}/", "runs/shipped/")
        init = training.get("init") or {}
        if str(init.get("path", "")).startswith(f"{runs}/"):
            init["path"] = init["path"].replace(f"{runs}/", "runs/shipped/")
    return training


def train(name: str, runs: Path, threads: int, root: Path, trained: bool = False) -> Path:
    """Trains detector ``name`` into ``runs`` (or, ``trained``, takes the runs already there) and
    installs it under ``root``; returns its folder. Only SHIPPED folders join the manifest."""
    from kpbench.fileio import write_json_atomic
    from kpbench.observations import weights

    dataset, extra = DETECTORS[name]
    out = runs / name
    installed = root.relative_to(REPOSITORY).as_posix()
    extra = [arg.format(installed=installed) for arg in extra]
    command = ["kpbench", "detector", "train", "--dataset", dataset, "--out", str(out), *COMMON, *extra]
    if not trained:
        _run(command, runs / f"{name}.log", threads)
    first = None
    if name in SECOND_PHASE:
        first, out = out, runs / f"{name}-2"
        command = ["kpbench", "detector", "train", "--dataset", dataset, "--out", str(out), *COMMON]
        command += ["--init", str(first), *SECOND_PHASE[name]]
        if not trained:
            _run(command, runs / f"{name}-2.log", threads)
    target = root / f"{name}-v{VERSION}"
    target.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(out / weights.WEIGHTS, target / weights.WEIGHTS)
    card = json.loads((out / weights.CONFIG).read_text())
    card["training"] = _portable(card.get("training", {}), runs)
    if first is not None:  # the card holds both phases; the time to train it is their sum
        before = _portable(json.loads((first / weights.CONFIG).read_text()).get("training", {}), runs)
        card["training"]["first_phase"] = before
        seconds = before.get("seconds", 0) + card["training"].get("seconds", 0)
        card["training"]["seconds_both_phases"] = round(seconds, 1)
    write_json_atomic(target / weights.CONFIG, card)
    if root == SHIPPED:
        weights.add_to_manifest(target)
    return target


def write_card(name: str, root: Path = SHIPPED) -> None:
    """The card's quality report, computed afresh: the dataset's test split and every frames of
    ``SPLITS`` (each also cross-fitted), as ``kpbench detector eval`` reports them."""
    from kpbench import datasets, software
    from kpbench.datasets.reader import KeypointFrames
    from kpbench.detector import evaluate
    from kpbench.fileio import write_json_atomic
    from kpbench.observations import weights

    folder = root / f"{name}-v{VERSION}"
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
    parser.add_argument("--candidates", action="store_true", help=f"install into {CANDIDATES.relative_to(REPOSITORY)}")
    parser.add_argument("--trained", action="store_true", help="install the runs in --runs instead of training")
    parser.add_argument("--no-cards", action="store_true", help="install without computing the cards' reports")
    args = parser.parse_args()
    args.runs.mkdir(parents=True, exist_ok=True)
    names = args.only or list(DETECTORS)
    root = CANDIDATES if args.candidates else SHIPPED
    if not args.cards_only:
        threads = max(1, 2 // args.parallel)
        with ThreadPoolExecutor(args.parallel) as pool:
            for target in pool.map(lambda name: train(name, args.runs, threads, root, args.trained), names):
                print(f"installed {target}")
    for name in [] if args.no_cards else names:
        write_card(name, root)
    from kpbench.observations.weights import weights_sha256

    print("declarations for kpbench.registry.WEIGHTS:")
    for name in DETECTORS:
        folder = root / f"{name}-v{VERSION}"
        if folder.exists():
            domain, family = name.split("-", 1)
            print(f'    WeightsPin({VERSION}, "{domain}", "{family}", "{weights_sha256(folder)}", "WHY"),')


if __name__ == "__main__":
    main()
