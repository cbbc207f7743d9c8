import pytest

# Two PPO updates of 2 envs x 16 steps, evaluated on 2 episodes: seconds, not minutes.
TINY = {
    "env": {"num_envs": 2},
    "runner": {"num_steps_per_env": 16},
    "algorithm": {"num_mini_batches": 2, "num_learning_epochs": 2},
    "evaluation": {"every_steps": 32, "episodes": 2},
}


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A finished two-update run of cheetah-joints: (folder, result)."""
    from kpbench.rl.train import train

    out = tmp_path_factory.mktemp("run")
    return out, train("cheetah-joints", 64, 1, out, overrides=TINY, progress=False)
