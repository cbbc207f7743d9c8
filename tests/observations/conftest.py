import pytest


@pytest.fixture(autouse=True)
def isolated_cache(tmp_path, monkeypatch):
    """Detector graphs exported by a test go to its own cache, never the user's."""
    monkeypatch.setenv("KPBENCH_HOME", str(tmp_path / "home"))
