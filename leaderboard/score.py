"""The scoring script: ``python leaderboard/score.py [FILES...] [--measure | --audit]`` = ``kpbench score``
with this folder's submissions, from any working directory."""

import sys
from pathlib import Path

from kpbench.cli import main

if __name__ == "__main__":
    here = Path(__file__).resolve().parent
    arguments = sys.argv[1:]
    # the board is written beside its submissions (given files alone are only checked)
    if "--submissions" not in arguments:
        arguments += ["--submissions", str(here / "submissions")]
    sys.exit(main(["score", *arguments]))
