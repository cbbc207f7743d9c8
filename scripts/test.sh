#!/usr/bin/env bash
# Sets up (if needed, with the test tools and the lock's versions), lints, and runs the test suite's
# default tier: every capability once, in minutes. `--slow` runs the slow tier instead (whole
# episodes on every id, packaging, Ray, Chromium, sandbox crashes, long trainings), `--all` both.
# Other arguments go to pytest, e.g. bash scripts/test.sh tests/rl -x, bash scripts/test.sh --slow tests/rl
# The tests run on every core (pytest-xdist, at most 4 workers; KPBENCH_TEST_WORKERS=N for N, 0 for
# one process): on 2 cores the default tier takes 3.8 min instead of 6.4.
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
workers=(-n "${KPBENCH_TEST_WORKERS:-auto}" --maxprocesses 4)
[ "${KPBENCH_TEST_WORKERS:-}" = 0 ] && workers=()
"$VENV/bin/python" -m pytest ${workers[@]+"${workers[@]}"} ${tier[@]+"${tier[@]}"} "$@"
