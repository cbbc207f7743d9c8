#!/usr/bin/env bash
# Maintainers: does the default test tier pass with every dependency at the floor setup.py states?
#
#   bash scripts/check_floors.sh            a fresh venv in a temporary folder with each ">=X" of
#                                           setup.py's install_requires installed as "==X" (all at
#                                           once), the test tools, then the default tier
#   KEEP=1 bash scripts/check_floors.sh     keep the venv (its path is printed) to look into a failure
#
# torch stays at the lock's version (its CPU build; older releases on PyPI are CUDA builds of
# several GB). Minari is left out: it needs numpy 2, above kpbench's floor, so its export tests
# are skipped here (scripts/refresh_lock.sh tests it at the newest versions).
set -euo pipefail
cd "$(dirname "$0")/.."
work=$(mktemp -d -t kpbench-floors.XXXXXX)
if [ -z "${KEEP:-}" ]; then trap 'rm -rf "$work"' EXIT; else echo "venv kept in $work/venv"; fi
python3 - > "$work/floors.txt" <<'PY'
import ast, pathlib, re
tree = ast.parse(pathlib.Path("setup.py").read_text())
call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "setup")
requires = next(k.value for k in call.keywords if k.arg == "install_requires")
for item in requires.elts:
    match = re.fullmatch(r"([A-Za-z0-9_.-]+)>=([^,;]+),<[^;]+", item.value)
    if match and match.group(1) != "torch":
        print(f"{match.group(1)}=={match.group(2)}")
PY
echo "floors:" $(cat "$work/floors.txt")
python3 -m venv "$work/venv"
pip=("$work/venv/bin/python" -m pip --disable-pip-version-check -q)
exec 2> >(grep -v "^WARNING: Location '.*' is ignored" >&2)  # this machine's extra package index, absent
"${pip[@]}" install "torch==$(sed -n 's/^torch==//p' requirements-lock.txt)" ${TORCH_INDEX:+--index-url "$TORCH_INDEX"}
tools=$(python3 -c "
import ast, pathlib
tree = ast.parse(pathlib.Path('setup.py').read_text())
docs = next(n.value for n in ast.walk(tree) if isinstance(n, ast.Assign) and getattr(n.targets[0], 'id', '') == 'DOCS')
call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, 'id', '') == 'setup')
extras = next(k.value for k in call.keywords if k.arg == 'extras_require')
test = extras.values[[k.value for k in extras.keys].index('test')]
print(' '.join(repr(e.value) for e in [*test.elts, *docs.elts] if isinstance(e, ast.Constant) and not e.value.startswith('minari')))
")
eval "\"\${pip[@]}\" install -e . $tools -c \"$work/floors.txt\""
"$work/venv/bin/python" -m pip --disable-pip-version-check list --format=freeze 2>/dev/null \
  | grep -iE "^($(sed 's/==.*//' "$work/floors.txt" | paste -sd'|'))=="
"$work/venv/bin/python" -m pytest -q -p no:cacheprovider "$@"
echo "the default tier passed with every floor of setup.py (torch at the lock's version)"
