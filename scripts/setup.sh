#!/usr/bin/env bash
# Sets up kpbench in ./.venv: the CPU build of PyTorch first (a bare "torch" would pull a
# multi-GB CUDA build), then kpbench and its test tools. Safe to run again; fast when done.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
"$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 10))' || {
  echo "kpbench needs Python >= 3.10 (found $("$PYTHON" --version 2>&1)); set PYTHON=..." >&2; exit 1; }

# Headless rendering uses Mesa's EGL; install it where it is missing and we may.
if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1 '; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing Mesa EGL (libegl1 libegl-mesa0 libgl1-mesa-dri)"
    apt-get update -qq && apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri >/dev/null
  else
    echo "warning: no libEGL found; rendering needs the Debian packages libegl1 libgl1-mesa-dri" >&2
  fi
fi

# The leaderboard test opens the generated page in headless Chromium (Debian's package).
if ! command -v chromium >/dev/null && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "installing Debian's chromium (for the leaderboard page test)"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi

[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
pip_install() {
  # Some machines list local package folders that do not exist; pip warns once per package.
  .venv/bin/python -m pip --disable-pip-version-check -q install "$@" \
    2> >(grep -v "^WARNING: Location '.*' is ignored" >&2)
}
.venv/bin/python -c 'import torch' 2>/dev/null || pip_install torch==2.13.0
# Reinstall whenever setup.py (and so the dependency list) changed since the last install.
stamp=$(sha256sum setup.py | cut -c1-16)
if [ "$(cat .venv/.kpbench-setup 2>/dev/null)" != "$stamp" ] || ! .venv/bin/kpbench --version >/dev/null 2>&1; then
  pip_install -e ".[test]"
  echo "$stamp" > .venv/.kpbench-setup
fi
echo "kpbench is set up in .venv ($(.venv/bin/kpbench --version))"
