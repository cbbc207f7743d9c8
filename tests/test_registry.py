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


def test_unversioned_id_is_the_newest(monkeypatch):
    new = max(registry.VERSIONS) + 1
    monkeypatch.setitem(registry.VERSIONS, new, dict(registry.VERSIONS[0]))
    registry.rebuild()
    try:
        assert kpbench.spec("walker-joints").version == new
        assert kpbench.spec("walker-joints-v0").version == 0
        assert f"walker-joints-v{new}" in kpbench.list_tasks() and "walker-joints-v0" not in kpbench.list_tasks()
    finally:
        monkeypatch.delitem(registry.VERSIONS, new)
        registry.rebuild()


def test_a_version_that_names_its_tasks_bumps_only_those(monkeypatch):
    new = max(registry.VERSIONS) + 1
    monkeypatch.setitem(registry.VERSIONS, new, dict(registry.VERSIONS[0], tasks=("walker-joints-textured",)))
    registry.rebuild()
    try:
        assert kpbench.spec("walker-joints-textured").version == new
        assert kpbench.spec("walker-joints").version == kpbench.spec("walker-joints-v0").version == 0
        assert registry.newest(kpbench.spec("walker-joints-textured-v0")).version == new
        with pytest.raises(UnknownTaskError):
            kpbench.spec(f"cheetah-joints-v{new}")
    finally:
        monkeypatch.delitem(registry.VERSIONS, new)
        registry.rebuild()


def test_learned_kp_tasks_are_at_v2_and_their_old_versions_stay():
    newest = {t.rsplit("-v", 1)[0]: int(t.rsplit("-v", 1)[1]) for t in kpbench.list_tasks()}
    assert {t for t, v in newest.items() if v} == {t for t in newest if "-learned-kp" in t}
    assert set(newest.values()) == {0, 2} and len(newest) == 32
    for old_id in ("walker-learned-kp-v0", "walker-learned-kp-v1", "cheetah-learned-kp-textured-v0"):
        old = kpbench.spec(old_id)
        new = registry.newest(old)
        assert new.version == 2 and old.detector != new.detector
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
