"""Maintainers: train kpbench's shipped learned-kp detectors and install them in the package.

    .venv/bin/python scripts/train_shipped_detectors.py --runs runs/shipped [--only NAME ...] [--parallel 2]

Each detector is trained by the ordinary `kpbench detector train` command (recorded in its card),
on its standard dataset, then copied into kpbench/detector/shipped/NAME/. The script prints the
sha256 pins for `registry.VERSIONS`: shipping new weights means declaring a new task version.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

SHIPPED = Path(__file__).resolve().parents[1] / "kpbench" / "detector" / "shipped"
# name -> (dataset, extra options). Textured backgrounds need the conditional decoder: keypoints
# alone cannot redraw a random texture. Budgets are sized to at most 30 minutes on a 2-core machine.
DETECTORS = {
    "cheetah-black": ("cheetah-black-10k-v0", ["--steps", "12000"]),
    "walker-black": ("walker-black-10k-v0", ["--steps", "12000"]),
    "cheetah-textured": ("cheetah-textured-10k-v0", ["--steps", "10000", "--conditional"]),
    "walker-textured": ("walker-textured-10k-v0", ["--steps", "10000", "--conditional"]),
}
# lr 1e-3 with a cosine decay to 1e-4 (the study's constant 1e-4 is about 3x slower to converge)
COMMON = ["--lr", "1e-3", "--lr-schedule", "cosine", "--seed", "0", "--eval-every", "2000"]


def train(name: str, runs: Path, threads: int) -> Path:
    dataset, extra = DETECTORS[name]
    out = runs / name
    command = ["kpbench", "detector", "train", "--dataset", dataset, "--out", str(out), *COMMON, *extra]
    log = runs / f"{name}.log"
    with open(log, "w") as handle:
        executable = [str(Path(sys.executable).with_name("kpbench")), *command[1:], "--threads", str(threads)]
        subprocess.run(executable, stdout=handle, stderr=subprocess.STDOUT, check=True)
    target = SHIPPED / name
    target.mkdir(parents=True, exist_ok=True)
    for file in ("detector.safetensors", "detector.json"):
        shutil.copyfile(out / file, target / file)
    return target


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, required=True, help="folder for the training runs and logs")
    parser.add_argument("--only", nargs="+", choices=list(DETECTORS))
    parser.add_argument("--parallel", type=int, default=1, help="trainings at once (threads split between them)")
    args = parser.parse_args()
    args.runs.mkdir(parents=True, exist_ok=True)
    names = args.only or list(DETECTORS)
    threads = max(1, 2 // args.parallel)
    with ThreadPoolExecutor(args.parallel) as pool:
        for target in pool.map(lambda name: train(name, args.runs, threads), names):
            print(f"installed {target}")
    from kpbench.detector.provider import weights_sha256

    print("pins for registry.VERSIONS:")
    for name in DETECTORS:
        if (SHIPPED / name).exists():
            print(f'    "{name}": "{weights_sha256(SHIPPED / name)}",')


if __name__ == "__main__":
    main()
