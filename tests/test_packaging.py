"""A non-editable install into a fresh virtual environment carries the task definitions."""

import ast
import json
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

import kpbench

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_wheel_installs_and_makes_a_task_outside_the_checkout(tmp_path):
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels), str(ROOT)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = wheels.glob("kpbench-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "kpbench/tasks/cheetah.py" in names and "kpbench/tasks/walker.py" in names
    from kpbench.observations import weights

    assert "kpbench/observations/shipped/manifest.json" in names
    for folder in weights.manifest().values():
        assert f"kpbench/observations/shipped/{folder}/detector.safetensors" in names
    assert "kpbench/baselines/ppo.toml" in names and "kpbench/baselines/walker-learned-kp.toml" in names

    fresh = tmp_path / "venv"
    venv.create(fresh, with_pip=True)
    python = fresh / "bin" / "python"
    # The fresh environment sees this one's third-party packages (no network needed), but not
    # its kpbench: the import below must come from the wheel.
    site = next(p for p in sys.path if p.endswith("site-packages"))
    fresh_site = next((fresh / "lib").glob("python*/site-packages"))
    (fresh_site / "deps.pth").write_text(site + "\n")
    subprocess.run([python, "-m", "pip", "install", "-q", "--no-deps", str(wheel)], check=True, timeout=300)
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    result = subprocess.run(
        [
            python,
            "-c",
            "import kpbench; env = kpbench.make('walker-true-kp'); print(kpbench.__file__, env.reset(seed=0)[0].shape);"
            "env = kpbench.make('cheetah-learned-kp-textured'); print(env.reset(seed=0)[0].shape);"
            "from kpbench.rl import config; print(config.resolve('walker-joints')['algorithm']['learning_rate'])",
        ],
        cwd=outside,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert str(fresh) in result.stdout and "(33,)" in result.stdout and "(29,)" in result.stdout
    assert "0.0003" in result.stdout  # the baseline configs travel with the package


def _install_requires() -> dict[str, Requirement]:
    """setup.py's install_requires, read from its source (running setup.py would build)."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    (requires,) = [k.value for k in ast.walk(tree) if isinstance(k, ast.keyword) and k.arg == "install_requires"]
    return {(r := Requirement(ast.literal_eval(element))).name: r for element in requires.elts}


def _floor(requirement: Requirement) -> Version:
    (floor,) = [Version(s.version) for s in requirement.specifier if s.operator == ">="]
    return floor


def test_the_documented_software_one_liner_works():
    one_liner = "import kpbench, json; print(json.dumps(kpbench.software.versions()))"
    result = subprocess.run([sys.executable, "-c", one_liner], capture_output=True, text=True, timeout=120, check=True)
    versions = json.loads(result.stdout)
    assert versions["kpbench"] == kpbench.__version__ and versions["gymnasium"]


def test_floors_are_releases_kpbench_works_with():
    requires = _install_requires()
    assert _floor(requires["gymnasium"]) >= Version("1.1")  # kpbench.vector declares AutoresetMode (1.1)
    # Below the versions that recorded the pinned dynamics the physics differ (MuJoCo 3.2.1 with
    # dm_control 1.0.22 moves the walker's state by 0.13 in 200 steps): the suite fails there.
    recorded = json.loads((ROOT / "tests" / "tasks" / "dynamics.json").read_text())["software"]
    assert _floor(requires["mujoco"]) >= Version(recorded["mujoco"])
    assert _floor(requires["dm-control"]) >= Version(recorded["dm_control"])
    lock = dict(line.split("==") for line in (ROOT / "requirements-lock.txt").read_text().split() if "==" in line)
    for name, requirement in requires.items():  # the lock stays inside every range
        if name in lock and name != "torch":  # the lock's torch is the CPU build, 2.13.0+cpu
            assert Version(lock[name]) in requirement.specifier, (name, lock[name], str(requirement))


def test_the_license_is_apache_2_0_everywhere_it_is_stated():
    assert (ROOT / "LICENSE").read_text().split()[:4] == ["Apache", "License", "Version", "2.0,"]
    assert 'license="Apache-2.0"' in (ROOT / "setup.py").read_text()
    cards = sorted((ROOT / "docs" / "cards").glob("*.md"))
    assert cards and all("\nlicense: apache-2.0\n" in card.read_text() for card in cards)
    from kpbench.observations import weights

    for folder in weights.manifest().values():
        assert weights.card(weights.SHIPPED / folder)["license"] == "Apache-2.0", folder


def test_the_changelog_keeps_a_changelog_with_this_version():
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert changelog.startswith("# Changelog\n") and "## [Unreleased]\n" in changelog
    assert f"## [{kpbench.__version__}]" in changelog and "[Keep a Changelog]" in changelog
