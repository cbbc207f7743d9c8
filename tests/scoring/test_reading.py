"""No file can stop or stall the board: each way a file can be hostile is that file's rejection."""

import json
import os

import pytest

from kpbench.cli import main
from kpbench.scoring import board

from .conftest import submission


def _text(change) -> str:
    """A valid submission's JSON text, changed by ``change`` (text -> text)."""
    return change(json.dumps(submission()))


def _seed_return(literal: str) -> str:
    return _text(lambda t: t.replace('"return": 500.0', f'"return": {literal}', 1))


def _with(**fields) -> str:
    return json.dumps(submission(**fields))


def _results(results) -> str:
    return json.dumps({**submission(), "results": results})


SEEDS = [{"seed": i, "return": 1.0} for i in range(101)]
HOSTILE = {
    "nested 100,000 deep": (
        _text(lambda t: t.replace('"synthetic"', "[" * 100_000 + "]" * 100_000)),
        "nested more than 16 levels deep",
    ),
    "a 5,000-digit integer": (_seed_return("1" * 5000), "an integer of 5,000 digits"),
    "10**400": (_seed_return(str(10**400)), "an integer of 401 digits"),
    "1e400": (_seed_return("1e400"), "the number 1e400 is too large"),
    "Infinity in a curve": (
        _text(lambda t: t.replace('"return": 500.0', '"return": 500.0, "curve": [[1000, Infinity]]', 1)),
        "Infinity is not a JSON number",
    ),
    "a duplicate key": (
        _text(lambda t: t.replace('"method": "PPO"', '"method": "PPO", "method": "Other"')),
        "key 'method' appears twice",
    ),
    "a 2 MB method name": (_with(method="x" * 2_000_000), "over 1,000,000 bytes"),
    "a method name over 100 characters": (_with(method="x" * 101), "method: 101 characters; at most 100"),
    "a method name on two lines": (_with(method="A\n## B"), "method: must be one line"),
    "a long description": (_with(description="x" * 2001), "description: 2,001 characters; at most 2,000"),
    "too many authors": (_with(authors=["A"] * 51), "authors: 51 names; at most 50"),
    "a long code_url": (_with(code_url="https://" + "x" * 500), "code_url: 508 characters; at most 500"),
    "a reference that is not a boolean": (_with(reference="yes"), "reference: must be true or false"),
    "101 seeds": (_results({"walker-joints-v0": {"env_steps": 1000, "seeds": SEEDS}}), "101 seeds; at most 100"),
    "101 tasks": (_results({f"t{i}": {} for i in range(101)}), "results: 101 tasks; at most 100"),
    "a list for a result": (_results({"walker-joints-v0": [1, 2, 3]}), "must be an object with env_steps and seeds"),
    "a curve of strings": (
        _text(lambda t: t.replace('"return": 500.0', '"return": 500.0, "curve": [["a", "b"]]', 1)),
        "curve: must be a list of [env_steps, return] pairs of numbers",
    ),
    "not UTF-8": (_with(method="caf\u00e9").encode("latin-1").replace(b"\\u00e9", b"\xe9"), "not UTF-8"),
}


@pytest.mark.parametrize("case", HOSTILE)
def test_a_hostile_file_is_rejected_with_its_reason_and_the_others_are_scored(case, write):
    text, reason = HOSTILE[case]
    good = write("good.json", submission("Good"))
    bad = write("bad.json", text)
    accepted, rejected = board.load([bad, good])
    assert [s.path for s in accepted] == [good]
    (rejection,) = rejected
    assert rejection.path == bad and any(reason in p for p in rejection.problems), rejection.problems
    assert all(p.startswith("bad.json: ") for p in rejection.problems)


def test_a_fifo_is_refused_without_being_opened(write, tmp_path):
    fifo = tmp_path / "submissions" / "fifo.json"
    write("good.json", submission("Good"))
    os.mkfifo(fifo)  # opening it would block until a writer came
    accepted, rejected = board.load([fifo])
    assert not accepted and rejected[0].problems == ["fifo.json: not a regular file; submit a plain JSON file"]


def test_a_symlinked_submission_is_refused_and_says_nothing_of_its_target(write, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "real.json").write_text(json.dumps(submission("Elsewhere")))
    links = tmp_path / "submissions"
    links.mkdir(exist_ok=True)
    for name, target in [("link.json", elsewhere / "real.json"), ("probe.json", tmp_path / "no-such-file")]:
        (links / name).symlink_to(target)
    accepted, rejected = board.load(sorted(links.glob("*.json")))
    assert not accepted and [r.problems for r in rejected] == [
        ["link.json: a symlink; submit the file itself"],
        ["probe.json: a symlink; submit the file itself"],
    ]


def test_problems_quote_little_of_the_file_and_stop_at_fifty(write):
    data = submission()
    data["results"]["walker-joints-v0"]["seeds"] = [{"seed": "x" * 5_000, "return": -1} for _ in range(100)]
    _, (rejection,) = board.load([write("bad.json", data)])
    assert (
        len(rejection.problems) == 51
        and rejection.problems[-1] == "bad.json: ... and 150 more problem(s); fix these first"
    )
    assert max(map(len, rejection.problems)) < 200


def test_the_board_is_written_whatever_the_hostile_files(write, measured, tmp_path, capsys):
    measured("good.json", submission("Good"))
    for case in ("nested 100,000 deep", "a 5,000-digit integer", "10**400", "a duplicate key"):
        write(f"{case}.json", HOSTILE[case][0])
    assert main(["score", "--reps", "20", "--submissions", str(tmp_path / "submissions"), "--out", str(tmp_path)]) == 2
    assert "4 submission(s) rejected" in capsys.readouterr().err
    readme = (tmp_path / "README.md").read_text()
    assert "| 1 | Good |" in readme
    assert "an integer of 401 digits" in readme and "nested more than 16 levels deep" in readme
