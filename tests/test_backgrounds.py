import hashlib

import numpy as np
import pytest

from kpbench import backgrounds
from kpbench.backgrounds import BACKGROUNDS

from conftest import random_actions

SKY_FACE, FLOOR_SHAPE = backgrounds.TEXTURED_SKYBOX_FACE, (300, 300)


def _digest(pool, index):
    sky, floor = backgrounds.pool_textures(pool, index, SKY_FACE, FLOOR_SHAPE)
    return hashlib.sha256(sky + floor).hexdigest()


def test_pools_have_the_declared_sizes_and_share_no_texture():
    train, heldout = BACKGROUNDS["textured"].pool, BACKGROUNDS["textured-heldout"].pool
    assert (train.size, heldout.size) == (100, 20)
    train_digests = {_digest(train, i) for i in range(train.size)}
    heldout_digests = {_digest(heldout, i) for i in range(heldout.size)}
    assert len(train_digests) == 100 and len(heldout_digests) == 20
    assert not train_digests & heldout_digests


def test_pool_textures_are_reproducible():
    pool = BACKGROUNDS["textured"].pool
    first = _digest(pool, 7)
    backgrounds.pool_textures.cache_clear()
    assert _digest(pool, 7) == first


def test_textured_background_changes_between_episodes(make_env):
    env = make_env("walker-pixels-textured")
    textures, corners = set(), set()
    for seed in range(6):
        frame, info = env.reset(seed=seed)
        textures.add(info["texture"])
        corners.add(frame[:8, :8].tobytes())
    assert len(textures) >= 5 and len(corners) >= 5
    assert all(texture.startswith("train-") for texture in textures)


def test_heldout_draws_only_heldout_textures(make_env):
    env = make_env("cheetah-pixels-textured-heldout")
    for seed in range(5):
        assert env.reset(seed=seed)[1]["texture"].startswith("heldout-")


def test_texture_option_picks_a_pool_entry(make_env):
    env = make_env("cheetah-pixels-textured")
    assert env.reset(seed=0, options={"texture": 42})[1]["texture"] == "train-042"
    with pytest.raises(ValueError, match="outside pool"):
        env.reset(options={"texture": 100})


def test_black_background_is_only_the_robot(make_env):
    env = make_env("cheetah-pixels")
    frame, _ = env.reset(seed=0)
    assert (frame.max(axis=2) == 0).mean() > 0.8  # mostly black: no skybox, no floor
    assert frame[-10:].max() == 0  # the floor below the robot is not drawn


@pytest.mark.parametrize("domain", ["cheetah", "walker"])
def test_backgrounds_leave_physics_unchanged(domain, make_env):
    envs = [make_env(f"{domain}-joints-{name}") for name in BACKGROUNDS]
    results = []
    for env in envs:
        env.reset(seed=3)
        results.append([env.step(action)[:2] for action in random_actions(300)])
    for other in results[1:]:
        for (obs_a, reward_a), (obs_b, reward_b) in zip(results[0], other):
            np.testing.assert_array_equal(obs_a, obs_b)
            assert reward_a == reward_b
