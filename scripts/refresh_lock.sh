#!/usr/bin/env bash
# Maintainers: move requirements-lock.txt to the newest versions setup.py allows, once they pass.
#
#   bash scripts/refresh_lock.sh                  a fresh venv with the newest allowed versions, then
#                                                 ruff and the whole test suite; if they pass, the lock
#                                                 is rewritten from that venv (review the diff, commit)
#   bash scripts/refresh_lock.sh --check PIN...   the same with PINs on top (e.g. rsl-rl-lib==5.5.1, the
#                                                 oldest supported releases), tests only: the lock stays
#   KEEP=1 bash scripts/refresh_lock.sh ...       keep the venv (its path is printed) to debug a failure
#
# torch stays at the lock's version: its CPU build comes from a separate index (scripts/setup.sh,
# TORCH_INDEX); move it by editing its line in the lock. A change of mujoco or dm_control can
# change the dynamics and so every score: the suite's dynamics test (tests/test_dynamics.py) fails
# then, and the tasks need a new version before the lock may move (README, Versioning).
set -euo pipefail
cd "$(dirname "$0")/.."

check=0
pins=()
if [ "${1:-}" = --check ]; then
  check=1
  shift
  pins=("$@")
  [ ${#pins[@]} -gt 0 ] || { echo "usage: bash scripts/refresh_lock.sh [--check PIN ...]" >&2; exit 2; }
elif [ $# -gt 0 ]; then
  echo "usage: bash scripts/refresh_lock.sh [--check PIN ...]" >&2
  exit 2
fi

work=$(mktemp -d -t kpbench-lock.XXXXXX)
if [ -z "${KEEP:-}" ]; then trap 'rm -rf "$work"' EXIT; else echo "venv kept in $work/venv"; fi
export KPBENCH_VENV=$work/venv KPBENCH_LOCK=none

bash scripts/setup.sh --test
if [ ${#pins[@]} -gt 0 ]; then
  "$KPBENCH_VENV/bin/python" -m pip --disable-pip-version-check -q install "${pins[@]}" \
    2> >(grep -v "^WARNING: Location '.*' is ignored" >&2)
fi
"$KPBENCH_VENV/bin/python" -m pip --disable-pip-version-check list --format=freeze 2>/dev/null \
  | grep -iE '^(mujoco|dm.control|gymnasium|torch|rsl.rl.lib|onnxruntime|numpy)=='
bash scripts/test.sh --all -q -p no:cacheprovider

if [ "$check" = 1 ]; then
  echo "passed with ${pins[*]} on top of the newest allowed versions; the lock is unchanged"
  exit 0
fi
new=$work/lock.txt
{
  echo "# The exact versions kpbench is tested with: scripts/setup.sh installs with these as"
  echo "# constraints (pip install -c). Written by scripts/refresh_lock.sh from a venv in which ruff"
  echo "# and the test suite passed, on Python $("$KPBENCH_VENV/bin/python" -c 'import platform; print(platform.python_version(), platform.machine())')."
  # pip, and kpbench itself, are not pinned; the +cpu of torch's CPU build is dropped so that the
  # line also matches the build of another index.
  "$KPBENCH_VENV/bin/python" -m pip --disable-pip-version-check freeze --all --exclude-editable 2>/dev/null \
    | grep -viE '^(pip|kpbench)==' | sed -E 's/^(torch==[^+]+)\+.*/\1/'
} > "$new"
diff -u requirements-lock.txt "$new" || true
mv "$new" requirements-lock.txt
echo "requirements-lock.txt refreshed; review the diff above and commit it"
