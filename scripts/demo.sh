#!/usr/bin/env bash
# One command for a newcomer: set everything up, list the tasks, and render a short
# keypoint-overlay video of walker-true-kp into out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/kpbench list
.venv/bin/kpbench render walker-true-kp --out out/walker-true-kp.mp4 --steps 300 --overlay-keypoints
.venv/bin/kpbench render walker-true-kp --out out/walker-true-kp.png --steps 60 --overlay-keypoints
echo "open out/walker-true-kp.mp4 (and out/walker-true-kp.png)"
