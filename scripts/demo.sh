#!/usr/bin/env bash
# One command for a newcomer: set everything up, list the tasks, and render short videos of the
# true keypoints (walker-true-kp) and of the shipped detector's learned ones (walker-learned-kp).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/kpbench list
.venv/bin/kpbench render walker-true-kp --out out/walker-true-kp.mp4 --steps 300 --overlay-keypoints
.venv/bin/kpbench render walker-learned-kp --out out/walker-learned-kp.mp4 --steps 300 --overlay-keypoints
.venv/bin/kpbench render cheetah-learned-kp --out out/cheetah-learned-kp.png --steps 60 --overlay-keypoints
echo "open out/walker-true-kp.mp4, out/walker-learned-kp.mp4 and out/cheetah-learned-kp.png"
