#!/usr/bin/env bash
# Sets up kpbench in ./.venv with the tested versions of requirements-lock.txt: the CPU build of
# PyTorch first (a bare "torch" would pull a multi-GB CUDA build), then kpbench and its test tools,
# every package at the version the lock names. Safe to run again; fast when done.
#
#   bash scripts/setup.sh          what the demo and kpbench need
#   bash scripts/setup.sh --test   also what only the tests need (Debian's Chromium, as root)
#
#   KPBENCH_VENV=DIR      the virtual environment (default .venv)
#   KPBENCH_LOCK=none     the newest versions setup.py allows instead of the lock (maintainers:
#                         scripts/refresh_lock.sh)
#   TORCH_INDEX=URL       where to find the CPU build of torch where this machine has none, e.g.
#                         https://download.pytorch.org/whl/cpu
#   KPBENCH_APT_WAIT=S    seconds to wait for another package manager to finish (default 600)
set -euo pipefail
cd "$(dirname "$0")/.."

WITH_TESTS=0
for arg in "$@"; do
  case "$arg" in
    --test) WITH_TESTS=1 ;;
    *) echo "usage: bash scripts/setup.sh [--test]" >&2; exit 2 ;;
  esac
done
VENV=${KPBENCH_VENV:-.venv}
LOCK=${KPBENCH_LOCK:-requirements-lock.txt}
APT_WAIT=${KPBENCH_APT_WAIT:-600}
TORCH_VERSION=$(sed -n 's/^torch==//p' requirements-lock.txt)

PYTHON=${PYTHON:-python3}
"$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 10))' || {
  echo "kpbench needs Python >= 3.10 (found $("$PYTHON" --version 2>&1)); set PYTHON=..." >&2; exit 1; }

# apt-get, waiting (up to APT_WAIT seconds) while another package manager holds its locks, as
# on a machine that runs unattended upgrades at boot; any other failure stops at once.
apt_install() {
  local log deadline=$((SECONDS + APT_WAIT))
  log=$(mktemp)
  until { apt-get -o DPkg::Lock::Timeout=30 update -qq && DEBIAN_FRONTEND=noninteractive \
          apt-get -o DPkg::Lock::Timeout=30 install -y -qq "$@" >/dev/null; } 2>"$log"; do
    if grep -qiE "could not get lock|unable to acquire|another process" "$log" && [ "$SECONDS" -lt "$deadline" ]; then
      echo "another package manager holds apt's lock; waiting (up to ${APT_WAIT}s in all)"
      sleep 10
    else
      cat "$log" >&2; rm -f "$log"
      echo "could not install $* with apt-get (see above)" >&2
      return 1
    fi
  done
  rm -f "$log"
}

can_apt() { [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; }

# Headless rendering uses Mesa's EGL; install it where it is missing and we may.
if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1 '; then
  if can_apt; then
    echo "installing Mesa EGL (libegl1 libegl-mesa0 libgl1-mesa-dri)"
    apt_install libegl1 libegl-mesa0 libgl1-mesa-dri
  else
    echo "warning: no libEGL found; rendering needs the Debian packages libegl1 libgl1-mesa-dri" >&2
  fi
fi

# Only the leaderboard page test needs a browser: it opens the page in headless Chromium.
if [ "$WITH_TESTS" = 1 ] && ! command -v chromium >/dev/null; then
  if can_apt; then
    echo "installing Debian's chromium (for the leaderboard page test)"
    apt_install chromium
  else
    echo "warning: no chromium; the leaderboard page test will be skipped" >&2
  fi
fi

[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
# pip's own lines, less the ones about packages already in place: each download with its size,
# then what it installs, so that a first install of several minutes shows where it is.
pip_install() {
  # Some machines list local package folders that do not exist; pip warns once per package.
  "$VENV/bin/python" -m pip --disable-pip-version-check install --progress-bar off "$@" \
    2> >(grep -v "^WARNING: Location '.*' is ignored" >&2) \
    | { grep --line-buffered -E "^(Collecting|  Downloading|Installing collected|Successfully)" \
    | sed -u 's/^/  pip: /' || true; }  # grep finds nothing when all is in place; pipefail keeps pip's status
}
if [ "$("$VENV/bin/python" -c 'import torch; print(torch.__version__.split("+")[0])' 2>/dev/null)" != "$TORCH_VERSION" ]; then
  echo "installing the CPU build of torch $TORCH_VERSION (about 200 MB to download; a minute or two)"
  pip_install "torch==$TORCH_VERSION" ${TORCH_INDEX:+--index-url "$TORCH_INDEX"}
fi

if [ "$LOCK" = none ]; then
  constraints=(--upgrade)  # the newest versions allowed (torch stays), setuptools included
  inputs=(setup.py)
else
  constraints=(-c "$LOCK")
  inputs=(setup.py "$LOCK")
fi
# Reinstall whenever the dependency list or the lock changed since the last install.
stamp=$(cat "${inputs[@]}" | sha256sum | cut -c1-16)
if [ "$(cat "$VENV/.kpbench-setup" 2>/dev/null)" != "$stamp" ] || ! "$VENV/bin/kpbench" --version >/dev/null 2>&1; then
  # The build backend comes from the lock too: no build isolation, which would take the newest
  # setuptools from the registry.
  echo "installing kpbench and its dependencies (dm_control, MuJoCo, ONNX Runtime, rsl-rl, ...; about a minute)"
  pip_install "${constraints[@]}" setuptools
  pip_install "${constraints[@]}" --no-build-isolation -e ".[test]"
  echo "$stamp" > "$VENV/.kpbench-setup"
fi
echo "kpbench is set up in $VENV ($("$VENV/bin/kpbench" --version); ${LOCK} versions)"
