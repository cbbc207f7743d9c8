"""The docs site builds offline with warnings as errors (so every internal link resolves), and its
generated pages come from the code."""

import subprocess
import sys
from pathlib import Path

import pytest

import kpbench

DOCS = Path(__file__).resolve().parents[1] / "docs"
pytest.importorskip("sphinx")
pytest.importorskip("myst_parser")
pytest.importorskip("furo")


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    build = subprocess.run(
        [sys.executable, "-m", "sphinx", "-E", "-W", "--keep-going", "-q", "-b", "html", str(DOCS), str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert build.returncode == 0, build.stderr[-4000:]
    return out


def test_the_site_builds_without_a_warning_and_has_every_page(site):
    for page in ("index", "getting-started", "tasks", "datasets", "detectors", "baselines", "api", "changelog"):
        assert (site / f"{page}.html").is_file() or (site / "generated" / f"{page}.html").is_file(), page


def test_the_task_table_lists_every_task_at_every_version(site):
    page = (DOCS / "generated" / "tasks.md").read_text()
    for task_id in kpbench.list_tasks(all_versions=True):
        assert f"`{task_id}`" in page


def test_the_cli_reference_has_every_command(site):
    from kpbench.cli import build_parser

    page = (DOCS / "generated" / "cli.md").read_text()
    commands = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    for name in commands.choices:
        assert f"## `kpbench {name}`" in page


@pytest.mark.slow  # a second whole build; the default tier builds the site once, with -W
def test_a_broken_internal_link_fails_the_build(tmp_path):
    """The check that keeps the links honest is real: a page linking to a missing page fails."""
    import shutil

    docs = tmp_path / "docs"
    shutil.copytree(DOCS, docs, ignore=shutil.ignore_patterns("_build", "generated", "*.mp4"))
    for name in ("baselines", "leaderboard", "CHANGELOG.md", "README.md"):  # what the pages embed
        (tmp_path / name).symlink_to(DOCS.parent / name)
    (docs / "getting-started.md").write_text(
        (docs / "getting-started.md").read_text() + "\nSee [nowhere](no-such-page.md).\n"
    )
    build = subprocess.run(
        [sys.executable, "-m", "sphinx", "-E", "-W", "-q", "-b", "html", str(docs), str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert build.returncode != 0 and "no-such-page.md" in build.stderr
