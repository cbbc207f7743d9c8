"""PPO configs: one TOML file per task in ``baselines/`` (installed as ``kpbench.baselines``),
each naming a base file (the study's Table 1, ``ppo.toml``) whose values it may override.

``resolve`` merges a task's file over its base into one plain dict, which a run records whole in
its ``config.json``; ``runner_config`` turns it into the dict rsl-rl's ``OnPolicyRunner`` takes.
"""

from __future__ import annotations

import copy
import math
import os
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from kpbench.errors import KpbenchError
from kpbench.fileio import portable_path

SECTIONS = ("env", "runner", "algorithm", "actor", "critic", "evaluation", "threads")


class ConfigError(KpbenchError):
    """A PPO config file that is missing, malformed, or names keys kpbench does not know."""


def config_dir() -> Path:
    """Where the baseline configs are: the repository's ``baselines/``, installed as a package."""
    from importlib.resources import files

    return Path(str(files("kpbench.baselines")))


def config_path(task_id: str) -> Path:
    """The baseline config of a task: ``baselines/{domain}-{observation}.toml``; the background
    does not change PPO's settings, so textured tasks share their black twin's file."""
    from kpbench import registry

    task = registry.spec(task_id)
    path = config_dir() / f"{task.domain}-{task.observation}.toml"
    if not path.is_file():
        raise ConfigError(f"{task.id}: no baseline config {path.name}; pass --config FILE (see baselines/ppo.toml)")
    return path


def _read(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise ConfigError(f"{path}: not a readable TOML config ({error})") from None


def merge(base: dict, override: dict) -> dict:
    """``override`` over ``base``, section by section (neither is changed)."""
    merged = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def _read_over_bases(path: Path, below: tuple[Path, ...] = ()) -> dict[str, Any]:
    """``path``'s values merged over its ``base`` file's, and so on down the chain."""
    own = _read(path)
    if "base" not in own:
        return own
    base = path.parent / own.pop("base")
    chain = (*below, path.resolve())
    if base.resolve() in chain:
        raise ConfigError(f"{path}: its base {base.name} names it again (a cycle of base files)")
    return merge(_read_over_bases(base, chain), own)


def resolve(task_id: str, path: str | os.PathLike | None = None) -> dict[str, Any]:
    """The full config for training ``task_id``: the file (default: the task's baseline config)
    merged over its ``base`` (which may name a base of its own), with ``task`` set to the
    canonical versioned id."""
    path = Path(path) if path is not None else config_path(task_id)
    config = _read_over_bases(path)
    unknown = sorted(set(config) - set(SECTIONS) - {"task"})
    missing = [section for section in SECTIONS if section not in config]
    if unknown or missing:
        raise ConfigError(
            f"{path}: unknown section(s) {unknown} / missing section(s) {missing}; see baselines/ppo.toml"
        )
    from kpbench import registry

    config["task"] = registry.spec(task_id).id
    # recorded in every result: the packaged file by its repository name, any other file without
    # this machine's folders
    packaged = path.resolve().parent == config_dir().resolve()
    config["source"] = f"baselines/{path.name}" if packaged else portable_path(path)
    return config


def override(config: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """``config`` with ``overrides`` (``--set`` values) applied; a key the config does not have is
    refused, so a typo cannot reach rsl-rl as an unknown keyword."""

    def check(node: dict, changes: dict, prefix: str) -> None:
        for key, value in changes.items():
            name = f"{prefix}{key}"
            if key not in node:
                known = ", ".join(f"{prefix}{k}" for k in sorted(node))
                raise ConfigError(f"--set {name}: no such key; known here: {known}")
            if isinstance(value, dict) and isinstance(node[key], dict):
                check(node[key], value, f"{name}.")

    check(config, overrides, "")
    return merge(config, overrides)


def runner_config(config: dict[str, Any]) -> dict[str, Any]:
    """A fresh dict for ``OnPolicyRunner`` (it pops ``class_name`` keys, so never reuse one)."""
    train = copy.deepcopy(config["runner"])
    for section in ("algorithm", "actor", "critic"):
        train[section] = copy.deepcopy(config[section])
    train["logger"] = "tensorboard"
    return train


# [env] keys that become keyword arguments of kpbench.make: they change the observation, so the
# run's task record (``TaskSpec.describe``) shows them and its results are named apart (run_name).
ENV_OPTIONS = ("include_confidence",)


def env_options(config: dict[str, Any]) -> dict[str, Any]:
    """The ``kpbench.make`` keyword arguments that ``config``'s [env] section sets."""
    return {key: config["env"][key] for key in ENV_OPTIONS if key in config["env"]}


def frame_downsample(config: dict[str, Any]) -> int:
    """[env] frame_downsample: the factor a pixels policy shrinks each frame by before its
    encoder (1 for every other observation); the exported policy applies it itself."""
    return int(config["env"].get("frame_downsample", 1))


def _variant(task: dict[str, Any]) -> str:
    """What a run's [env] options made of its task's observation: ``confidence``, or nothing."""
    return "confidence" if task.get("include_confidence") else ""


def run_name(task: dict[str, Any]) -> str:
    """The name of a run's results and policy: the task id, ``-confidence`` appended where the
    learned keypoints' confidences were part of the observation."""
    return task["id"] + (f"-{_variant(task)}" if _variant(task) else "")


def observation_family(task: dict[str, Any]) -> str:
    """A run's row and panel: its observation, ``learned-kp+confidence`` for a confidence run."""
    return task["observation"] + (f"+{_variant(task)}" if _variant(task) else "")


def steps_per_update(config: dict[str, Any]) -> int:
    """Env steps collected between two PPO updates: envs x steps per env."""
    return int(config["env"]["num_envs"]) * int(config["runner"]["num_steps_per_env"])


# The values a run may be given, checked before any work (a NaN learning rate or 10^9 envs fails
# here in one line, not as a traceback from deep inside rsl-rl or an hour into a run). Keys not
# listed (class names, model options) are checked by rsl-rl as it builds the runner.
MAX_ENVS = 1024  # envs of one run (each a MuJoCo physics; async: spread over worker processes)
MAX_STEPS_PER_UPDATE = 1_000_000  # the rollout buffer holds this many observations at once
ACTIVATIONS = ("elu", "selu", "relu", "crelu", "lrelu", "tanh", "sigmoid", "softplus", "gelu", "swish", "mish")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _integer(low: int, high: int | None = None):
    def check(value: Any) -> str | None:
        if isinstance(value, int) and not isinstance(value, bool) and low <= value and (high is None or value <= high):
            return None
        return f"a whole number from {low:,}" + (f" to {high:,}" if high else " up")

    return check


def _real(low: float, high: float | None = None, low_open: bool = False):
    def check(value: Any) -> str | None:
        above = _is_number(value) and (value > low if low_open else value >= low)
        if above and (high is None or value <= high):
            return None
        bound = f"{'>' if low_open else '>='} {low:g}" + (f" and <= {high:g}" if high is not None else "")
        return f"a finite number {bound}"

    return check


def _choice(*options: str):
    return lambda value: None if value in options else "one of " + ", ".join(options)


def _flag(value: Any) -> str | None:
    return None if isinstance(value, bool) else "true or false"


def _layers(value: Any) -> str | None:
    widths = isinstance(value, list) and value and all(_integer(1, 65_536)(width) is None for width in value)
    return None if widths and len(value) <= 16 else "a list of 1 to 16 layer widths from 1 to 65,536"


RULES: dict[str, Any] = {
    "env.num_envs": _integer(1, MAX_ENVS),
    "env.vectorization": _choice("sync", "async"),
    "env.frame_downsample": _integer(1, 16),
    "env.include_confidence": _flag,
    "runner.num_steps_per_env": _integer(1, MAX_STEPS_PER_UPDATE),
    "runner.save_interval": _integer(1),
    "runner.check_for_nan": _flag,
    "algorithm.learning_rate": _real(0, 1, low_open=True),
    "algorithm.schedule": _choice("fixed", "adaptive"),
    "algorithm.desired_kl": _real(0, low_open=True),
    "algorithm.gamma": _real(0, 1),
    "algorithm.lam": _real(0, 1),
    "algorithm.clip_param": _real(0, low_open=True),
    "algorithm.entropy_coef": _real(0),
    "algorithm.value_loss_coef": _real(0),
    "algorithm.use_clipped_value_loss": _flag,
    "algorithm.max_grad_norm": _real(0, low_open=True),
    "algorithm.num_learning_epochs": _integer(1, 1000),
    "algorithm.num_mini_batches": _integer(1, MAX_STEPS_PER_UPDATE),
    "algorithm.normalize_advantage_per_mini_batch": _flag,
    "algorithm.share_cnn_encoders": _flag,
    "algorithm.optimizer": _choice("adam", "adamw", "sgd", "rmsprop"),
    "evaluation.every_steps": _integer(1),
    "evaluation.episodes": _integer(1, 1000),
    "threads.update": _integer(1, 256),
    "threads.rollout": _integer(1, 256),
    **{f"{model}.hidden_dims": _layers for model in ("actor", "critic")},
    **{f"{model}.activation": _choice(*ACTIVATIONS) for model in ("actor", "critic")},
    **{f"{model}.obs_normalization": _flag for model in ("actor", "critic")},
    **{f"{model}.distribution_cfg.init_std": _real(0, low_open=True) for model in ("actor",)},
}


def _lookup(config: dict[str, Any], name: str) -> tuple[bool, Any]:
    node: Any = config
    for key in name.split("."):
        if not isinstance(node, dict) or key not in node:
            return False, None
        node = node[key]
    return True, node


def validate(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` itself, once every value in ``RULES`` is in range and one PPO update holds at least
    a sample per minibatch; else a ``ConfigError`` naming the first bad value and what it may be."""
    where = f"(in {config.get('source', 'the config')} or a --set)"
    for name, rule in RULES.items():
        present, value = _lookup(config, name)
        problem = rule(value) if present else None
        if problem:
            raise ConfigError(f"{name} = {_toml(value)}: expected {problem} {where}")
    per_update = steps_per_update(config)
    if per_update > MAX_STEPS_PER_UPDATE:
        raise ConfigError(
            f"env.num_envs x runner.num_steps_per_env = {per_update:,} env steps per update: expected at most "
            f"{MAX_STEPS_PER_UPDATE:,} {where}"
        )
    minibatches = config["algorithm"]["num_mini_batches"]
    if minibatches > per_update:  # fewer need not divide it: rsl-rl splits an update unevenly then
        raise ConfigError(
            f"algorithm.num_mini_batches = {minibatches:,}: more minibatches than the {per_update:,} env steps of "
            f"an update (env.num_envs x runner.num_steps_per_env) {where}"
        )
    return config


def _toml(value: Any) -> str:
    """``value`` as it is spelled in a config file or a ``--set``."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def prepare(
    task_id: str, path: str | os.PathLike | None = None, overrides: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The checked config of a run: ``resolve``, then the ``--set`` ``overrides``, then ``validate``."""
    return validate(override(resolve(task_id, path), overrides or {}))
