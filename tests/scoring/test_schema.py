import copy
import dataclasses

import pytest

from kpbench import registry
from kpbench.scoring.schema import validate

from .conftest import submission


def test_a_valid_submission_has_no_problems():
    assert validate(submission(), "ok.json") == []


def test_a_claim_is_optional():
    data = submission()
    for result in data["results"].values():
        for entry in result["seeds"]:
            del entry["return"]
    assert validate(data, "ok.json") == []


def test_a_null_claim_is_refused_not_shown_as_nan():
    data = submission()
    data["results"]["walker-joints-v0"]["seeds"][1]["return"] = None
    assert validate(data, "null.json") == [
        "null.json: results.walker-joints-v0.seeds[1].return: must be a number, got null; leave the field out "
        "to claim nothing"
    ]


def _with(change) -> dict:
    data = copy.deepcopy(submission())
    change(data)
    return data


CASES = {
    "unknown task id": (
        lambda d: d["results"].update({"cheetah-jionts-v0": d["results"]["cheetah-joints-v0"]}),
        "results.cheetah-jionts-v0.task: unknown task id (unknown kpbench task id 'cheetah-jionts-v0': did you mean",
    ),
    "unversioned id": (
        lambda d: d["results"].update({"walker-true-kp": d["results"].pop("walker-joints-v0")}),
        "results.walker-true-kp.task: give the versioned id, walker-true-kp-v0",
    ),
    "return above 1000": (
        lambda d: d["results"]["cheetah-joints-v0"]["seeds"][1].update({"return": 1200.0}),
        "results.cheetah-joints-v0.seeds[1].return: 1200.0 is outside [0, 1000]",
    ),
    "negative return": (
        lambda d: d["results"]["cheetah-joints-v0"]["seeds"][0].update({"return": -3}),
        "seeds[0].return: -3 is outside [0, 1000]",
    ),
    "NaN": (
        lambda d: d["results"]["walker-joints-v0"]["seeds"][2].update({"return": float("nan")}),
        "seeds[2].return: is NaN",
    ),
    "too few seeds": (
        lambda d: d["results"]["walker-joints-v0"]["seeds"].pop(),
        "results.walker-joints-v0.seeds: 2 seed(s); at least 3 are required",
    ),
    "duplicate seeds": (
        lambda d: d["results"]["walker-joints-v0"]["seeds"][2].update({"seed": 0}),
        "seeds[2].seed: duplicate seed 0",
    ),
    "budget above the track limit": (
        lambda d: d["results"]["cheetah-joints-v0"].update({"env_steps": 5_000_000}),
        "results.cheetah-joints-v0.env_steps: 5,000,000 is above the largest track's limit (1,000,000)",
    ),
    "missing field": (lambda d: d.pop("authors"), "bad.json: authors: missing field"),
    "wrong type": (lambda d: d.update({"method": 7}), "bad.json: method: must be a string, got int"),
    "wrong type of return": (
        lambda d: d["results"]["cheetah-joints-v0"]["seeds"][0].update({"return": "high"}),
        "seeds[0].return: must be a number, got 'high'",
    ),
    "schema version": (lambda d: d.update({"schema_version": 3}), "schema_version: is 3; this scorer reads version 2"),
    "schema version 1": (
        lambda d: d.update({"schema_version": 1}),
        "schema_version: is 1; this scorer reads version 2; set it to 2: claims are optional now",
    ),
    "two spellings of one task": (
        lambda d: d["results"].update({"kpbench/cheetah-joints-black-v0": d["results"]["cheetah-joints-v0"]}),
        "results.kpbench/cheetah-joints-black-v0: kpbench/cheetah-joints-black-v0 and cheetah-joints-v0 are one task",
    ),
    "one policy path for two seeds": (
        lambda d: [
            s.update({"policy": "./p.onnx" if s["seed"] else "p.onnx"})
            for s in d["results"]["walker-joints-v0"]["seeds"]
        ],
        "results.walker-joints-v0.seeds[1].policy: the file seeds[0] names; a seed is an independent training run",
    ),
    "software not an object": (
        lambda d: d.update({"software": "mujoco 4"}),
        "bad.json: software: must be an object; give package names and version strings",
    ),
    "software version not a string": (
        lambda d: d.update({"software": {"mujoco": 4.0, "dm_control": "x" * 65}}),
        "bad.json: software.mujoco: must be a version string of at most 64 characters",
    ),
    "generalization without trained_on": (
        lambda d: d["results"].update({"walker-learned-kp-textured-heldout-v2": d["results"]["walker-joints-v0"]}),
        "trained_on: generalization results must be trained on walker-learned-kp-textured-v2, got None",
    ),
}


@pytest.mark.parametrize("case", CASES)
def test_each_kind_of_malformed_submission_gets_its_message(case):
    change, message = CASES[case]
    problems = validate(_with(change), "bad.json")
    assert any(message in p for p in problems), problems
    assert all(p.startswith("bad.json: ") for p in problems)


def test_all_problems_are_reported_at_once():
    def break_many(d):
        d.pop("code_url")
        d["results"]["cheetah-joints-v0"]["seeds"][0]["return"] = 2000
        d["results"]["walker-joints-v0"]["seeds"] = d["results"]["walker-joints-v0"]["seeds"][:1]

    problems = validate(_with(break_many), "bad.json")
    assert len(problems) == 3, problems


def test_a_task_version_that_is_not_current_is_valid_and_ranks_in_its_own_track(monkeypatch):
    from kpbench.scoring.schema import track_of

    bumped = dataclasses.replace(registry.spec("cheetah-joints"), version=5)
    monkeypatch.setattr(registry, "REGISTRY", registry.Registry((*registry.declarations(), bumped)))
    assert validate(submission(), "old.json") == []
    old, new = track_of(registry.spec("cheetah-joints-v0"), 1_000_000), track_of(bumped, 1_000_000)
    assert old != new and (old.superseded, new.superseded) == (0, None)
    assert old.name == "joints · black · 1M · v0, superseded" and new.name == "joints · black · 1M"
    assert old.slug == "joints-black-1M-v0" != new.slug


def test_not_an_object():
    assert validate([1, 2], "list.json") == ["list.json: not a JSON object; see leaderboard/example_submission.json"]


def test_the_documented_example_is_valid_and_the_json_schema_names_the_same_version():
    import json
    from pathlib import Path

    from kpbench.scoring.schema import SCHEMA_VERSION

    folder = Path(__file__).resolve().parents[2] / "leaderboard"
    assert validate(json.loads((folder / "example_submission.json").read_text()), "example.json") == []
    schema = json.loads((folder / "submission.schema.json").read_text())
    assert schema["properties"]["schema_version"]["const"] == SCHEMA_VERSION


def test_the_json_schema_states_the_limits_that_validate_and_reading_enforce():
    import json
    from pathlib import Path

    from kpbench.scoring import reading, schema

    folder = Path(__file__).resolve().parents[2] / "leaderboard"
    properties = json.loads((folder / "submission.schema.json").read_text())["properties"]
    assert {k: properties[k]["maxLength"] for k in ("method", "code_url", "description")} == {
        k: schema.TEXT_LIMITS[k] for k in ("method", "code_url", "description")
    }
    assert properties["authors"]["maxItems"] == schema.MAX_AUTHORS
    assert properties["authors"]["items"]["maxLength"] == schema.TEXT_LIMITS["authors"]
    results = properties["results"]
    assert (
        results["maxProperties"] == schema.MAX_TASKS and results["propertyNames"]["maxLength"] == schema.MAX_ID_LENGTH
    )
    seeds = results["additionalProperties"]["properties"]["seeds"]
    assert seeds["maxItems"] == schema.MAX_SEEDS
    seed = seeds["items"]["properties"]
    assert seed["seed"]["maximum"] == 10**reading.MAX_DIGITS - 1 == -seed["seed"]["minimum"]
    assert seed["policy"]["maxLength"] == schema.MAX_PATH_LENGTH
    assert seed["curve"]["maxItems"] == schema.MAX_CURVE_POINTS
    assert properties["software"]["maxProperties"] == schema.MAX_VERSION_LENGTH


def test_values_at_the_limits_are_valid():
    from kpbench.scoring import schema

    data = submission("m" * schema.TEXT_LIMITS["method"], description="d\n" * 1000, authors=["a" * 100] * 50)
    data["results"]["walker-joints-v0"]["seeds"] = [
        {"seed": i, "return": 1.0, "curve": [[1, 2.0]] * 1000} for i in range(schema.MAX_SEEDS)
    ]
    assert validate(data, "ok.json") == []


@pytest.mark.parametrize("field", ["method", "description"])
def test_a_lone_surrogate_in_a_text_field_is_a_problem_not_a_crash(field):
    """JSON allows "\\ud800"; written into the board it raised UnicodeEncodeError."""
    data = _with(lambda d: d.update({field: "ok \ud800"}))
    assert any(f"{field}: holds a lone UTF-16 surrogate" in p for p in validate(data, "s.json"))


@pytest.mark.parametrize(
    ("field", "text"),
    [
        ("method", "PPO \u202e)1 elbaT"),
        ("description", "a\u200bb"),
        ("method", "\ufeffPPO"),
        ("method", "rs\u00adl"),  # a soft hyphen
        ("method", "PPO\U000e0041"),  # a tag character
        ("method", "PPO \u3164"),  # a Hangul filler, a blank letter
    ],
)
def test_invisible_or_direction_changing_characters_are_refused(field, text):
    """U+202E showed a method name reversed on the board; a zero-width space hid inside a name."""
    problems = validate(_with(lambda d: d.update({field: text})), "s.json")
    assert any(f"{field}: holds U+" in p and "invisible or direction-changing" in p for p in problems), problems


def test_a_trained_on_longer_than_any_id_is_a_plain_problem():
    def long_trained_on(d):
        d["results"]["walker-learned-kp-textured-heldout-v2"] = dict(d["results"]["walker-joints-v0"])
        d["results"]["walker-learned-kp-textured-heldout-v2"]["trained_on"] = (
            "walker-learned-kp-textured-v" + "9" * 5000
        )

    problems = validate(_with(long_trained_on), "long.json")
    assert any(
        "trained_on: generalization results must be trained on walker-learned-kp-textured-v2" in p for p in problems
    )
    assert not any("could not check" in p for p in problems), problems
