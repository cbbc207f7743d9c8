"""A non-editable install into a fresh virtual environment carries the task definitions."""

import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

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
