import dataclasses

import gymnasium
import numpy as np
import pytest

import kpbench
from kpbench import registry
from kpbench.errors import UnknownArgumentError, UnknownTaskError


def test_matrix_is_generated_from_declarations():
    ids = kpbench.list_tasks()
    assert len(ids) == len(set(ids)) == 2 * 4 * 4
    assert "walker-true-kp-v0" in ids and "cheetah-pixels-textured-heldout-v0" in ids
    assert "walker-learned-kp-textured-heldout-v2" in ids


@pytest.mark.parametrize(
    "spelling",
    [
        "walker-true-kp",
        "walker-true-kp-v0",
        "walker-true-kp-black",
        "walker-true-kp-black-v0",
        "kpbench/walker-true-kp-v0",
    ],
)
def test_spellings_resolve_to_one_spec(spelling):
    assert kpbench.spec(spelling) == kpbench.spec("walker-true-kp-v0")


def test_background_and_version_parse():
    task = kpbench.spec("walker-joints-textured-heldout-v0")
    assert (task.domain, task.observation, task.background, task.version) == ("walker", "joints", "textured-heldout", 0)
    assert task.render == kpbench.spec("cheetah-pixels").render
    assert task.render.width == task.render.height == 128 and not task.render.shadows


def _with(*extra):
    """The shipped registry plus ``extra`` declarations."""
    return registry.Registry((*registry.declarations(), *extra))


def test_unversioned_id_is_the_newest(monkeypatch):
    new = 7
    bumped = [dataclasses.replace(kpbench.spec(t), version=new) for t in kpbench.list_tasks() if "-joints" in t]
    monkeypatch.setattr(registry, "REGISTRY", _with(*bumped))
    assert kpbench.spec("walker-joints").version == new
    assert kpbench.spec("walker-joints-v0").version == 0
    assert f"walker-joints-v{new}" in kpbench.list_tasks() and "walker-joints-v0" not in kpbench.list_tasks()


def test_a_new_version_bumps_only_the_tasks_it_declares(monkeypatch):
    bumped = dataclasses.replace(kpbench.spec("walker-joints-textured"), version=3)
    monkeypatch.setattr(registry, "REGISTRY", _with(bumped))
    assert kpbench.spec("walker-joints-textured").version == 3
    assert kpbench.spec("walker-joints").version == kpbench.spec("walker-joints-v0").version == 0
    assert registry.newest(kpbench.spec("walker-joints-textured-v0")).version == 3
    with pytest.raises(UnknownTaskError):
        kpbench.spec("cheetah-joints-v3")


def test_a_task_declared_twice_is_refused():
    with pytest.raises(ValueError, match="walker-joints-v0 is declared twice"):
        _with(kpbench.spec("walker-joints"))


def test_the_registry_is_built_once_and_not_by_side_effects():
    assert not hasattr(registry, "rebuild") and not hasattr(registry, "VERSIONS")
    assert tuple(registry.REGISTRY.specs.values()) == registry.declarations()


def test_each_weights_pin_declares_learned_kp_on_its_family_s_backgrounds():
    from kpbench.backgrounds import BACKGROUNDS

    learned = {t.id: t for t in registry.declarations() if t.observation == "learned-kp"}
    expected = {
        (pin.domain, background, pin.version): pin.sha256
        for pin in registry.WEIGHTS
        for background, b in BACKGROUNDS.items()
        if b.detector_family == pin.family
    }
    assert {(t.domain, t.background, t.version): t.weights_sha256 for t in learned.values()} == expected
    assert {t.weights_sha256 for t in registry.declarations() if t.observation != "learned-kp"} == {None}


def test_every_id_of_the_old_version_table_is_still_declared():
    # The ids of the registry before it became typed records (VERSIONS 0, 1, 2): none may vanish.
    old = {
        f"{d}-{o}{b}-v0"
        for d in ("cheetah", "walker")
        for o in ("joints", "true-kp", "pixels", "learned-kp")
        for b in ("", "-textured", "-textured-heldout", "-default")
    }
    old |= {"walker-learned-kp-v1"} | {
        f"{d}-learned-kp{b}-v2"
        for d in ("cheetah", "walker")
        for b in ("", "-textured", "-textured-heldout", "-default")
    }
    old |= {"cheetah-learned-kp-v3", "walker-learned-kp-v3"}  # v3: black only (the coverage detectors)
    assert set(kpbench.list_tasks(all_versions=True)) == old


@pytest.mark.parametrize(
    "task_id", ["walker-joints", "cheetah-pixels-textured", "walker-learned-kp", "cheetah-true-kp"]
)
def test_observation_shape_from_the_spec_equals_the_env_s(task_id):
    env = kpbench.make(task_id)
    try:
        assert kpbench.observation_shape(task_id) == env.observation_space.shape
    finally:
        env.close()


@pytest.mark.parametrize("bad", ["", None, 3])
def test_an_empty_or_non_string_id_is_a_clear_error(bad):
    with pytest.raises(UnknownTaskError, match="non-empty string"):
        kpbench.make(bad)


def test_learned_kp_tasks_are_at_v3_on_black_v2_elsewhere_and_their_old_versions_stay():
    newest = {t.rsplit("-v", 1)[0]: int(t.rsplit("-v", 1)[1]) for t in kpbench.list_tasks()}
    assert {t for t, v in newest.items() if v} == {t for t in newest if "-learned-kp" in t}
    assert {t for t, v in newest.items() if v == 3} == {"cheetah-learned-kp", "walker-learned-kp"}
    assert set(newest.values()) == {0, 2, 3} and len(newest) == 32
    for old_id, version in [
        ("walker-learned-kp-v0", 3),
        ("walker-learned-kp-v1", 3),
        ("cheetah-learned-kp-v2", 3),
        ("cheetah-learned-kp-textured-v0", 2),
    ]:
        old = kpbench.spec(old_id)
        new = registry.newest(old)
        assert new.version == version and old.weights_sha256 != new.weights_sha256
        assert old.render == new.render and old.episode_steps == new.episode_steps
    with pytest.raises(UnknownTaskError):
        kpbench.spec("cheetah-learned-kp-v1")  # versions are per task: cheetah went from v0 to v2


@pytest.mark.parametrize(
    "bad, suggestion",
    [("walker-jionts", "walker-joints"), ("cheetah-pixel", "cheetah-pixels"), ("walker-true-kp-v7", "walker-true-kp")],
)
def test_unknown_id_names_the_closest_ids(bad, suggestion):
    with pytest.raises(UnknownTaskError, match=suggestion) as caught:
        kpbench.make(bad)
    assert "\n" not in str(caught.value)


def test_unknown_kwargs_are_refused_by_name():
    with pytest.raises(TypeError, match="'frame_skip'"):
        kpbench.make("walker-joints", frame_skip=2)


def test_unknown_kwargs_through_gymnasium_make_get_kpbench_s_message():
    with pytest.raises(UnknownArgumentError, match=r"unknown keyword argument\(s\) \['frame_skip'\]; accepted"):
        gymnasium.make("kpbench/walker-joints-v0", frame_skip=2)


def test_gymnasium_make_knows_the_episode_length():
    env = gymnasium.make("kpbench/cheetah-joints-v0")
    try:
        assert env.spec.max_episode_steps == kpbench.spec("cheetah-joints").episode_steps == 1000
        env.reset(seed=0)
        steps, done = 0, False
        while not done:
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            steps, done = steps + 1, terminated or truncated
        assert steps == 1000 and truncated and not terminated
    finally:
        env.close()


def test_gymnasium_registration_matches_kpbench_make():
    env = gymnasium.make("kpbench/walker-joints-v0")
    ours = kpbench.make("walker-joints")
    try:
        np.testing.assert_array_equal(env.reset(seed=5)[0], ours.reset(seed=5)[0])
        assert all(f"kpbench/{task_id}" in gymnasium.registry for task_id in kpbench.list_tasks())
    finally:
        env.close()
        ours.close()


def test_a_textured_task_has_a_held_out_twin_and_no_other_background_does():
    twin = registry.heldout_twin(registry.spec("walker-learned-kp-textured"))
    assert twin.id == "walker-learned-kp-textured-heldout-v2" and twin.background == "textured-heldout"
    for task_id in ("walker-learned-kp", "cheetah-pixels-textured-heldout", "cheetah-joints-default"):
        assert registry.heldout_twin(registry.spec(task_id)) is None
