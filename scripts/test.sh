#!/usr/bin/env bash
# Sets up (if needed, with the test tools and the lock's versions), lints, and runs the test suite.
# Arguments go to pytest, e.g. bash scripts/test.sh tests/rl -x
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --test
VENV=${KPBENCH_VENV:-.venv}
"$VENV/bin/ruff" check .
"$VENV/bin/python" -m pytest "$@"
