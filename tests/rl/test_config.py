import pytest

from kpbench.rl import config
from kpbench.rl.cli import parse_overrides


def test_task_files_resolve_to_the_studys_table_1_in_full():
    resolved = config.resolve("walker-joints")
    algorithm, actor, critic = resolved["algorithm"], resolved["actor"], resolved["critic"]
    assert resolved["task"] == "walker-joints-v0"
    assert (algorithm["learning_rate"], algorithm["gamma"], algorithm["clip_param"]) == (3e-4, 0.99, 0.2)
    assert (algorithm["entropy_coef"], algorithm["schedule"]) == (1e-4, "fixed")
    assert actor["hidden_dims"] == critic["hidden_dims"] == [256, 256]
    assert actor["activation"] == critic["activation"] == "relu"
    assert actor["obs_normalization"] and critic["obs_normalization"]
    per_update = config.steps_per_update(resolved)
    assert per_update == 4000 and per_update // algorithm["num_mini_batches"] == 250  # Table 1: about 256


def test_a_task_file_overrides_its_base_and_textured_tasks_share_the_black_file():
    assert config.resolve("cheetah-learned-kp")["env"]["vectorization"] == "async"
    assert config.resolve("cheetah-joints")["env"]["vectorization"] == "sync"
    assert config.config_path("walker-learned-kp-textured").name == "walker-learned-kp.toml"


def test_runner_config_is_a_fresh_dict_each_time():
    resolved = config.resolve("cheetah-joints")
    first = config.runner_config(resolved)
    first["algorithm"].pop("class_name")  # as OnPolicyRunner does
    assert config.runner_config(resolved)["algorithm"]["class_name"] == "PPO"


def test_missing_or_malformed_configs_name_the_problem(tmp_path, monkeypatch):
    with monkeypatch.context() as patch:
        patch.setattr(config, "config_dir", lambda: tmp_path)
        with pytest.raises(config.ConfigError, match=r"no baseline config cheetah-pixels\.toml"):
            config.resolve("cheetah-pixels")
    bad = tmp_path / "bad.toml"
    bad.write_text("[env\nnum_envs = 2")
    with pytest.raises(config.ConfigError, match="not a readable TOML config"):
        config.resolve("cheetah-joints", bad)
    partial = tmp_path / "partial.toml"
    partial.write_text("[env]\nnum_envs = 2\n[optimiser]\nlr = 1\n")
    with pytest.raises(config.ConfigError, match=r"unknown section\(s\) \['optimiser'\]"):
        config.resolve("cheetah-joints", partial)


def test_set_overrides_parse_toml_values():
    items = ["algorithm.learning_rate=1e-4", "env.vectorization=async", "actor.hidden_dims=[64, 64]"]
    assert parse_overrides(items) == {
        "algorithm": {"learning_rate": 1e-4},
        "env": {"vectorization": "async"},
        "actor": {"hidden_dims": [64, 64]},
    }
    with pytest.raises(Exception, match=r"expected SECTION\.KEY=VALUE"):
        parse_overrides(["learning_rate"])


def test_an_override_of_a_key_the_config_lacks_is_refused():
    resolved = config.resolve("cheetah-joints")
    assert config.override(resolved, {"algorithm": {"learning_rate": 1e-4}})["algorithm"]["learning_rate"] == 1e-4
    with pytest.raises(
        config.ConfigError, match=r"--set algorithm\.learnig_rate: no such key; known here: .*learning_rate"
    ):
        config.override(resolved, {"algorithm": {"learnig_rate": 1e-4}})


def test_the_pixels_files_chain_two_bases_and_a_cycle_of_bases_is_refused(tmp_path):
    resolved = config.resolve("walker-pixels-textured")
    assert resolved["task"] == "walker-pixels-textured-v0" and resolved["source"] == "baselines/walker-pixels.toml"
    assert resolved["actor"]["class_name"] == resolved["critic"]["class_name"] == "CNNModel"
    assert resolved["actor"]["hidden_dims"] == [256, 256] and resolved["algorithm"]["learning_rate"] == 3e-4  # ppo.toml
    assert resolved["algorithm"]["share_cnn_encoders"] and config.frame_downsample(resolved) == 2  # pixels.toml
    assert config.frame_downsample(config.resolve("walker-joints")) == 1
    (tmp_path / "a.toml").write_text('base = "b.toml"\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\n')
    with pytest.raises(config.ConfigError, match="a cycle of base files"):
        config.resolve("walker-pixels", tmp_path / "a.toml")


def test_every_baseline_config_passes_its_own_checks():
    bases = {"ppo": "cheetah-joints", "pixels": "cheetah-pixels", "learned-kp-confidence": "cheetah-learned-kp"}
    for path in sorted(config.config_dir().glob("*.toml")):
        assert config.prepare(bases.get(path.stem, path.stem), path)["source"] == f"baselines/{path.name}"


HOSTILE = [
    ("algorithm.learning_rate=nan", r"algorithm\.learning_rate = nan: expected a finite number > 0 and <= 1"),
    ("algorithm.learning_rate=inf", r"algorithm\.learning_rate = inf: expected a finite number"),
    ("algorithm.learning_rate=-1e-4", r"algorithm\.learning_rate = -0\.0001: expected a finite number > 0"),
    ('algorithm.learning_rate="3e-4"', r"algorithm\.learning_rate = \"3e-4\": expected a finite number"),
    ("env.num_envs=0", r"env\.num_envs = 0: expected a whole number from 1 to 1,024"),
    ("env.num_envs=1000000000", r"env\.num_envs = 1000000000: expected a whole number from 1 to 1,024"),
    ("env.num_envs=2.5", r"env\.num_envs = 2\.5: expected a whole number"),
    ("env.num_envs=true", r"env\.num_envs = true: expected a whole number"),
    ("env.vectorization=fork", r"env\.vectorization = \"fork\": expected one of sync, async"),
    ("evaluation.every_steps=-100000", r"evaluation\.every_steps = -100000: expected a whole number from 1 up"),
    ("evaluation.episodes=0", r"evaluation\.episodes = 0: expected a whole number from 1 to 1,000"),
    ("runner.save_interval=-1", r"runner\.save_interval = -1: expected a whole number from 1 up"),
    ("runner.num_steps_per_env=0", r"runner\.num_steps_per_env = 0"),
    ("runner.check_for_nan=1", r"runner\.check_for_nan = 1: expected true or false"),
    ("algorithm.gamma=-0.99", r"algorithm\.gamma = -0\.99: expected a finite number >= 0 and <= 1"),
    ("algorithm.gamma=1.5", r"algorithm\.gamma = 1\.5"),
    ("algorithm.lam=nan", r"algorithm\.lam = nan"),
    ("algorithm.clip_param=0", r"algorithm\.clip_param = 0: expected a finite number > 0"),
    ("algorithm.clip_param=-0.2", r"algorithm\.clip_param = -0\.2"),
    ("algorithm.entropy_coef=-1", r"algorithm\.entropy_coef = -1: expected a finite number >= 0"),
    ("algorithm.max_grad_norm=0", r"algorithm\.max_grad_norm = 0"),
    ("algorithm.desired_kl=-inf", r"algorithm\.desired_kl = -inf"),
    ("algorithm.num_learning_epochs=0", r"algorithm\.num_learning_epochs = 0"),
    ("algorithm.num_mini_batches=0", r"algorithm\.num_mini_batches = 0"),
    ("algorithm.num_mini_batches=4001", r"num_mini_batches = 4,001: more minibatches than the 4,000 env steps"),
    ("algorithm.schedule=cosine", r"algorithm\.schedule = \"cosine\": expected one of fixed, adaptive"),
    ("algorithm.optimizer=lion", r"algorithm\.optimizer = \"lion\""),
    ("actor.hidden_dims=[]", r"actor\.hidden_dims = \[\]: expected a list of 1 to 16 layer widths"),
    ("critic.hidden_dims=[256, -1]", r"critic\.hidden_dims = \[256, -1\]"),
    ("actor.activation=relu6", r"actor\.activation = \"relu6\""),
    ("actor.distribution_cfg.init_std=0", r"actor\.distribution_cfg\.init_std = 0"),
    ("threads.update=0", r"threads\.update = 0: expected a whole number from 1 to 256"),
    ("runner.num_steps_per_env=1000000", r"env\.num_envs x runner\.num_steps_per_env = 8,000,000 env steps per update"),
]


@pytest.mark.parametrize(("item", "message"), HOSTILE, ids=[item for item, _ in HOSTILE])
def test_hostile_set_values_are_refused_in_one_line_before_any_work(item, message, tmp_path, capsys):
    from kpbench.cli import main

    with pytest.raises(config.ConfigError, match=message):
        config.prepare("walker-joints", overrides=parse_overrides([item]))
    out = tmp_path / "run"
    assert main(["train", "walker-joints", "--steps", "4000", "--out", str(out), "--set", item]) == 2
    [line] = capsys.readouterr().err.splitlines()
    assert line.startswith("kpbench train: error: ") and "(in baselines/walker-joints.toml or a --set)" in line
    assert not out.exists()  # no folder, no env, no torch thread started
