import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from kpbench import registry
from kpbench.scoring import board, measurement

# two episodes, one worker start: for tests that run real measurements (``small_plan`` makes it the board's)
PLAN = measurement.Plan(first=2, batch=1, target_se=1e9, most=2)


@pytest.fixture
def small_plan(monkeypatch):
    """Makes ``PLAN`` kpbench's plan for the test: the board ranks only records made under
    kpbench's plan, and a test's two-episode measurements are not."""
    monkeypatch.setattr(measurement, "DEFAULT_PLAN", PLAN)
    return PLAN


def submission(method="PPO", results=None, steps=1_000_000, **extra) -> dict:
    """A valid submission: ``results`` maps task ids to per-seed returns."""
    results = results or {"cheetah-joints-v0": [500.0, 520.0, 480.0], "walker-joints-v0": [700.0, 650.0, 800.0]}
    return {
        "schema_version": 2,
        "method": method,
        "authors": ["A. Author"],
        "code_url": "https://example.org/code",
        "description": "synthetic",
        "results": {
            task: {"env_steps": steps, "seeds": [{"seed": i, "return": r} for i, r in enumerate(returns)]}
            for task, returns in results.items()
        },
        **extra,
    }


def load(*paths):
    """``board.load`` of ``paths`` with the reference listing of their folder."""
    return board.load(list(paths), board.read_references(board.references_path(paths[0].parent)))


@pytest.fixture
def write(tmp_path):
    def write(name: str, data) -> object:
        path = tmp_path / "submissions" / name
        path.parent.mkdir(exist_ok=True)
        if isinstance(data, bytes):
            path.write_bytes(data)
        else:
            path.write_text(data if isinstance(data, str) else json.dumps(data))
        return path

    return write


@pytest.fixture
def reference(write):
    """Writes a reference submission and records it in the listing, as kpbench reference-submission does."""

    def reference(name: str, data) -> object:
        path = write(name, {**data, "reference": True})
        board.record_reference(path, board.references_path(path.parent))
        return path

    return reference


def constant_record(task_id: str, sha256: str, mean: float) -> dict:
    """A measurement record of a policy whose every episode returns ``mean``, under kpbench's plan
    (30 episodes for a steady policy): consistent, as a measurement makes it (the board's tests
    need no run)."""
    return measurement.measure(task_id, sha256, lambda seeds: np.full(len(seeds), float(mean)))


@pytest.fixture
def measured(write, reference, tmp_path):
    """Writes a submission whose every seed ships a policy file of its own, and records a
    measurement of each in ``tmp_path``/measurements.json: ``means`` (task -> per-seed measured
    means; default: the claims)."""

    def measured(name: str, data: dict, means: dict | None = None, is_reference: bool = False):
        records = measurement.load(tmp_path)
        for task_id, result in data["results"].items():
            canonical = registry.spec(task_id).id
            values = (means or {}).get(task_id) or [s["return"] for s in result["seeds"]]
            for entry, mean in zip(result["seeds"], values):
                content = f"{name} {canonical} {entry['seed']}".encode()
                entry["policy"] = f"{Path(name).stem}-{canonical}-{entry['seed']}.onnx"
                write(entry["policy"], content)
                sha256 = hashlib.sha256(content).hexdigest()
                records.measurements[measurement.key(canonical, sha256)] = constant_record(canonical, sha256, mean)
        records.save(tmp_path)
        return (reference if is_reference else write)(name, data)

    return measured
