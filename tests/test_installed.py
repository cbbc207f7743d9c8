"""What a user who runs ``pip install kpbench`` and never clones gets: ``kpbench score FILE``
compares the file with the shipped reference results, and ``kpbench data get NAME --generate``
collects with the shipped policies and gives the catalogue's bytes. The wheel is built from this
checkout and installed into a fresh virtual environment; every command runs there, from a folder
outside the checkout, with PYTHONPATH unset, so that nothing can be read from the clone."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

from kpbench import datasets
from kpbench.datasets import catalogue
from kpbench.fileio import file_sha256
from kpbench.scoring import measurement
from tests.scoring import onnx_models
from tests.scoring.conftest import constant_record

ROOT = Path(__file__).resolve().parents[1]
POLICY = "baselines/policies/walker-joints-v0-seed0.onnx"
pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict:
    """The wheel's path and names, and a fresh venv with it installed (its third-party packages
    are this environment's: no network needed; its kpbench is the wheel's)."""
    folder = tmp_path_factory.mktemp("installed")
    wheels = folder / "wheels"
    command = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels)]
    subprocess.run([*command, str(ROOT)], check=True, capture_output=True, timeout=300)
    (wheel,) = wheels.glob("kpbench-*.whl")
    fresh = folder / "venv"
    venv.create(fresh, with_pip=True)
    python = fresh / "bin" / "python"
    environment = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "KPBENCH_CATALOGUE")}
    environment["KPBENCH_HOME"] = str(folder / "home")
    install = [python, "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)]
    subprocess.run(install, check=True, timeout=300, env=environment)
    # only now this environment's packages: pip would have taken its kpbench for the wheel's
    site = next(p for p in sys.path if p.endswith("site-packages"))
    (next((fresh / "lib").glob("python*/site-packages")) / "deps.pth").write_text(site + "\n")
    outside = folder / "elsewhere"
    outside.mkdir()
    return {"wheel": wheel, "venv": fresh, "python": python, "cwd": outside, "env": environment}


def _run(installed: dict, *argv: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(a) for a in argv],
        cwd=cwd or installed["cwd"],
        env=installed["env"],
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_the_wheel_ships_the_reference_board_and_only_the_catalogue_s_policies(installed):
    with zipfile.ZipFile(installed["wheel"]) as wheel:
        sizes = {info.filename: (info.file_size, info.compress_size) for info in wheel.infolist()}
    assert "kpbench/scoring/reference_board.json" in sizes
    policies = {name for name in sizes if name.startswith("kpbench/baselines/policies/")}
    needed = {f"kpbench/{path}" for entry in catalogue.load().values() for path, _ in entry.policies}
    assert policies == needed
    added = sum(sizes[name][1] for name in policies) + sizes["kpbench/scoring/reference_board.json"][1]
    assert added < 5_000_000, f"the shipped policies and reference board add {added:,} bytes to the wheel"
    result = _run(
        installed,
        installed["python"],
        "-c",
        "import kpbench, kpbench.baselines; from kpbench.datasets import sources; "
        "print(kpbench.__file__); print(kpbench.baselines.__file__); print(sources.shipped_policies())",
    )
    assert result.returncode == 0, result.stderr
    for line in result.stdout.split():
        assert Path(line).is_relative_to(installed["venv"]) and not Path(line).is_relative_to(ROOT), line


def test_score_outside_a_clone_compares_the_file_with_the_shipped_references(installed):
    folder = installed["cwd"] / "submission"
    folder.mkdir()
    seeds, records = [], measurement.Records({}, {})
    for seed in range(3):  # policies of its own, with measurements recorded beside it
        model = onnx_models.linear(0.05 * (seed + 1))
        (folder / f"p{seed}.onnx").write_bytes(model)
        seeds.append({"seed": seed, "return": 450.0, "policy": f"p{seed}.onnx"})
        sha256 = hashlib.sha256(model).hexdigest()
        records.measurements[measurement.key("cheetah-joints-v0", sha256)] = constant_record(
            "cheetah-joints-v0", sha256, 300.0 + seed
        )
    records.save(installed["cwd"] / "leaderboard")
    mine = {
        "schema_version": 2,
        "method": "Mine",
        "authors": ["A. Author"],
        "code_url": "https://example.org/code",
        "description": "policies of its own",
        "results": {"cheetah-joints-v0": {"env_steps": 1_000_000, "seeds": seeds}},
    }
    (folder / "mine.json").write_text(json.dumps(mine))
    result = _run(installed, installed["venv"] / "bin" / "kpbench", "score", "--reps", "200", "submission/mine.json")
    assert result.returncode == 0, result.stderr
    rows = {line.split("|")[2].strip(): line.split("|") for line in result.stdout.splitlines() if line.startswith("| ")}
    assert rows["Mine"][7].strip() != "-"  # P(> PPO joints)
    assert "PPO (rsl-rl, the study's Table 1) (reference)" in rows
    assert "https://github.com/kpbench/kpbench/blob/main/leaderboard/measurements.json" in result.stdout
    result = _run(installed, installed["venv"] / "bin" / "kpbench", "score", "--no-references", "submission/mine.json")
    assert result.returncode == 0 and "(reference)" not in result.stdout, result.stderr
    # the reference's own policy files, as someone else's: refused from a pip install too
    shutil.copy(ROOT / "baselines" / "policies" / "cheetah-joints-v0-seed0.onnx", folder / "p0.onnx")
    result = _run(installed, installed["venv"] / "bin" / "kpbench", "score", "--reps", "200", "submission/mine.json")
    assert result.returncode == 2 and "a copy of a kpbench reference policy" in result.stderr, result.stderr


def test_data_get_generate_outside_a_clone_collects_with_the_shipped_policies(installed, tmp_path, monkeypatch):
    """A small dataset with a policy source, collected here from the checkout, is what the
    installed package generates elsewhere from its catalogue entry: the same sha256."""
    monkeypatch.chdir(ROOT)
    plan = datasets.Plan("walker-joints", 42, ("random", f"policy:{POLICY}@0.1"), seed=3, episode_steps=21)
    made = datasets.collect(plan, tmp_path / "walker-tiny-v0.h5", progress=False)
    entry = datasets.publish(made)
    assert entry["policies"] == {POLICY: file_sha256(ROOT / POLICY)}
    (installed["cwd"] / "catalogue.json").write_text(json.dumps({"datasets": [entry]}))
    kpbench = installed["venv"] / "bin" / "kpbench"
    result = _run(installed, kpbench, "data", "get", "walker-tiny-v0", "--generate", "--catalogue", "catalogue.json")
    assert result.returncode == 0, result.stderr
    got = Path(result.stdout.strip().splitlines()[-1])
    assert got.is_relative_to(installed["env"]["KPBENCH_HOME"]) and file_sha256(got) == entry["sha256"]
    # and every catalogue policy resolves, by its sha256, to a file of the installed package
    check = (
        "from kpbench.datasets import catalogue; from kpbench.fileio import file_sha256\n"
        "for entry in catalogue.load().values():\n"
        "    for path, file in entry.policy_files().items():\n"
        "        assert file_sha256(file) == dict(entry.policies)[path]; print(file)\n"
    )
    result = _run(installed, installed["python"], "-c", check)
    assert result.returncode == 0, result.stderr
    files = set(result.stdout.split())
    assert len(files) == len({sha for e in catalogue.load().values() for _, sha in e.policies})
    assert all(Path(f).is_relative_to(installed["venv"]) for f in files)
