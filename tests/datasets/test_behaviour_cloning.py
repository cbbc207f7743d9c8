"""The README's behaviour-cloning example runs end to end: episodes in, a policy evaluated on the
learned-kp task that made the observations, a report out."""

import json
import subprocess
import sys
from pathlib import Path

from kpbench import datasets

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "behaviour_cloning.py"


def test_it_fits_and_evaluates_on_the_task_of_the_observations(action_dataset, tmp_path):
    # one evaluation episode: one env, stepped in the script's own process (no worker to start)
    report = tmp_path / "bc.json"
    args = ["--dataset", str(action_dataset), "--epochs", "2", "--episodes", "1", "--json", str(report)]
    done = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    data = json.loads(report.read_text())
    assert data["task"].startswith("walker-learned-kp-v") and data["observation"] == "learned_kp"
    train = datasets.load(action_dataset, split="train", kind="episodes", observations=["joints"])
    assert data["training_steps"] == sum(e.total_steps for e in train) == 40
    assert data["bc_return"]["episodes"] == 1 and data["bc_return"]["mean"] >= 0
    assert "BC on learned_kp" in done.stdout
