"""The scoring script: ``python leaderboard/score.py [FILES...] [--verify]`` = ``kpbench score``."""

import sys
from pathlib import Path

from kpbench.cli import main

if __name__ == "__main__":
    here = Path(__file__).resolve().parent
    arguments = sys.argv[1:]
    if "--out" not in arguments:
        arguments += ["--out", str(here)]
    sys.exit(main(["score", *arguments]))
