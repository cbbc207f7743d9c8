#!/usr/bin/env bash
# One command for a newcomer: set everything up, list the tasks, render short videos of the true
# keypoints (walker-true-kp) and of the shipped detector's learned ones (walker-learned-kp), then
# train PPO briefly on cheetah-joints and evaluate the exported ONNX policy. Each part says what it
# does before it starts and how long it took when done, and the last lines sum them up.
set -euo pipefail
cd "$(dirname "$0")/.."

PARTS=6
part=0
summary=()
started=$SECONDS
# run TITLE COMMAND...: announces part N of PARTS, runs it, and notes its wall time.
run() {
  local title=$1 start=$SECONDS
  shift
  part=$((part + 1))
  echo
  echo "==> [$part/$PARTS] $title"
  "$@"
  summary+=("$(printf '  %-58s %4ds' "[$part/$PARTS] $title" $((SECONDS - start)))")
}

run "set up .venv (the first run downloads and installs torch and the rest: minutes)" bash scripts/setup.sh
run "list the tasks" .venv/bin/kpbench list
run "render walker-true-kp, true keypoints (300 steps)" \
  .venv/bin/kpbench render walker-true-kp --out out/walker-true-kp.mp4 --steps 300 --overlay-keypoints --policy reference
run "render walker-learned-kp and cheetah-learned-kp, the detector's keypoints" bash -c '
  .venv/bin/kpbench render walker-learned-kp --out out/walker-learned-kp.mp4 --steps 300 --overlay-keypoints --policy reference
  .venv/bin/kpbench render cheetah-learned-kp --out out/cheetah-learned-kp.png --steps 60 --overlay-keypoints'
# 40k env steps; the reference baselines train 1M (kpbench train --help).
run "train PPO on cheetah-joints for 40,000 env steps" \
  .venv/bin/kpbench train cheetah-joints --steps 40000 --out out/cheetah-joints --set evaluation.every_steps=20000
run "evaluate the exported ONNX policy (3 episodes)" \
  .venv/bin/kpbench evaluate cheetah-joints --policy out/cheetah-joints/policy.onnx --episodes 3 \
  --json out/evaluation.json

echo
echo "demo done in $((SECONDS - started))s:"
printf '%s\n' "${summary[@]}"
echo "open out/walker-true-kp.mp4, out/walker-learned-kp.mp4 and out/cheetah-learned-kp.png;"
echo "the PPO run is in out/cheetah-joints (tensorboard --logdir out/cheetah-joints)"
