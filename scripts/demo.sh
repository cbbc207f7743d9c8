#!/usr/bin/env bash
# One command for a newcomer: set everything up, list the tasks, render short videos of the true
# keypoints (walker-true-kp) and of the shipped detector's learned ones (walker-learned-kp), then
# train PPO briefly on cheetah-joints and evaluate the exported ONNX policy.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/kpbench list
.venv/bin/kpbench render walker-true-kp --out out/walker-true-kp.mp4 --steps 300 --overlay-keypoints --policy reference
.venv/bin/kpbench render walker-learned-kp --out out/walker-learned-kp.mp4 --steps 300 --overlay-keypoints --policy reference
.venv/bin/kpbench render cheetah-learned-kp --out out/cheetah-learned-kp.png --steps 60 --overlay-keypoints
# 40k env steps (about 20 s); the reference baselines train 1M (kpbench train --help).
.venv/bin/kpbench train cheetah-joints --steps 40000 --out out/cheetah-joints --set evaluation.every_steps=20000
.venv/bin/kpbench evaluate cheetah-joints --policy out/cheetah-joints/policy.onnx --episodes 3 --json out/evaluation.json
echo "open out/walker-true-kp.mp4, out/walker-learned-kp.mp4 and out/cheetah-learned-kp.png;"
echo "the PPO run is in out/cheetah-joints (tensorboard --logdir out/cheetah-joints)"
