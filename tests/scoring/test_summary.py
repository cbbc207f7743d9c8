"""The README's results table is the one the committed measurements give."""

from pathlib import Path

from kpbench.scoring import summary

ROOT = Path(__file__).resolve().parents[2]


def test_the_readme_table_is_what_the_committed_measurements_give():
    expected = summary.table(ROOT / "leaderboard")
    assert expected in (ROOT / "README.md").read_text(), (
        "README.md's results table is not what leaderboard/measurements.json gives; paste the output of "
        "`python -m kpbench.scoring.summary`:\n" + expected
    )
