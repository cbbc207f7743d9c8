import gymnasium
import numpy as np
import pytest

import kpbench
from kpbench import registry
from kpbench.errors import UnknownTaskError


def test_matrix_is_generated_from_declarations():
    ids = kpbench.list_tasks()
    assert len(ids) == len(set(ids)) == 2 * 4 * 4
    assert "walker-true-kp-v0" in ids and "cheetah-pixels-textured-heldout-v0" in ids
    assert "walker-learned-kp-textured-heldout-v0" in ids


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
    newer = dict(registry.VERSIONS[0])
    monkeypatch.setitem(registry.VERSIONS, 1, newer)
    registry.rebuild()
    try:
        assert kpbench.spec("walker-joints").version == 1
        assert kpbench.spec("walker-joints-v0").version == 0
        assert "walker-joints-v1" in kpbench.list_tasks() and "walker-joints-v0" not in kpbench.list_tasks()
    finally:
        monkeypatch.delitem(registry.VERSIONS, 1)
        registry.rebuild()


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


def test_gymnasium_registration_matches_kpbench_make():
    env = gymnasium.make("kpbench/walker-joints-v0")
    ours = kpbench.make("walker-joints")
    try:
        np.testing.assert_array_equal(env.reset(seed=5)[0], ours.reset(seed=5)[0])
        assert all(f"kpbench/{task_id}" in gymnasium.registry for task_id in kpbench.list_tasks())
    finally:
        env.close()
        ours.close()
