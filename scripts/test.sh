#!/usr/bin/env bash
# Sets up (if needed, with the test tools and the lock's versions), lints, and runs the test suite's
# default tier: every capability once, in minutes. `--slow` runs the slow tier instead (whole
# episodes on every id, packaging, Ray, Chromium, sandbox crashes, long trainings), `--all` both.
# Other arguments go to pytest, e.g. bash scripts/test.sh tests/rl -x, bash scripts/test.sh --slow tests/rl
set -euo pipefail
cd "$(dirname "$0")/.."
tier=()
case "${1:-}" in
--slow) tier=(-m slow) && shift ;;
--all) tier=(-m "") && shift ;;
esac
bash scripts/setup.sh --test
VENV=${KPBENCH_VENV:-.venv}
"$VENV/bin/ruff" check .
"$VENV/bin/python" -m pytest ${tier[@]+"${tier[@]}"} "$@"
