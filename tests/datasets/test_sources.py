import numpy as np
import pytest

from kpbench import datasets
from kpbench.datasets import sources
from kpbench.datasets.reader import KeypointFrames
from kpbench.errors import InvalidArgumentError


def test_held_source_keeps_each_random_action_for_5_to_20_steps(tmp_path):
    plan = datasets.Plan("walker-joints", 120, ("held",), seed=3, episode_steps=60, shards=1)
    datasets.collect(plan, tmp_path / "held.h5", progress=False)
    frames = KeypointFrames(tmp_path / "held.h5", "all")
    batch = frames.batch(np.arange(len(frames)))
    assert frames.info()["sources"] == ["held"]
    for episode in np.unique(batch["episode"]):
        actions = batch["actions"][batch["episode"] == episode][:-1]  # the last frame has no action
        changes = np.flatnonzero(np.any(np.diff(actions, axis=0) != 0, axis=1)) + 1
        runs = np.diff(np.r_[0, changes, len(actions)])
        assert len(runs) >= 2
        assert (runs[1:-1] >= sources.HeldActions.HOLD[0]).all() and (runs <= sources.HeldActions.HOLD[1]).all()
        assert np.abs(actions).max() <= 1


def test_unknown_sources_name_held_among_the_choices():
    assert isinstance(sources.parse("held"), sources.HeldActions)
    with pytest.raises(InvalidArgumentError, match="held"):
        sources.parse("hold")
