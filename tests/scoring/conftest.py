import json

import pytest

from kpbench.scoring import board


def submission(method="PPO", results=None, steps=1_000_000, **extra) -> dict:
    """A valid submission: ``results`` maps task ids to per-seed returns."""
    results = results or {"cheetah-joints-v0": [500.0, 520.0, 480.0], "walker-joints-v0": [700.0, 650.0, 800.0]}
    return {
        "schema_version": 1,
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
