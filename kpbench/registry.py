"""The task registry: one ``TaskSpec`` record per id and version, declared below and built once.

Ids read ``{domain}-{obs}[-{background}][-vN]``. No background means ``black``; no version means
the newest, as in Gymnasium. Anything that can change a score lives in ``TaskSpec``; changing it
means declaring a new record with a higher version, while the old records stay (old results stay
comparable). Every observation starts at version 0 on every domain and background; the learned-kp
tasks exist where ``WEIGHTS`` pins weights for them.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import re
from collections.abc import Iterable

from kpbench.backgrounds import BACKGROUNDS, TEXTURED_SKYBOX_FACE
from kpbench.errors import UnknownTaskError
from kpbench.observations import PROVIDERS, observation_space
from kpbench.spec import DEFAULT_BACKGROUND, GYM_NAMESPACE, RenderSettings, TaskSpec
from kpbench.tasks import DOMAINS

__all__ = [
    "REGISTRY",
    "WEIGHTS",
    "Registry",
    "TaskSpec",
    "WeightsPin",
    "declarations",
    "list_tasks",
    "newest",
    "observation_shape",
    "register_with_gymnasium",
    "spec",
]


@dataclasses.dataclass(frozen=True)
class WeightsPin:
    """Learned-kp weights for one robot, at one task version, for the backgrounds of one family
    (``Background.detector_family``): the sha256 of the weights file, and why they changed."""

    version: int
    domain: str
    family: str
    sha256: str
    why: str = ""


# Each new set of shipped weights is a new task version of the learned-kp tasks it serves.
WEIGHTS = (
    WeightsPin(0, "cheetah", "black", "911bb6a98dc1d3165881e184920c50633518f6bc20e69af1c344358bdeab429b"),
    WeightsPin(0, "walker", "black", "65409c1fcb1899935c5e11b25c13a69c45561a2f71eb9198a56b5e749d59459e"),
    WeightsPin(0, "cheetah", "textured", "1ec8873bced0e963ceb67de13f4d587279848a557f659c4a0fb5eb04c157d32e"),
    WeightsPin(0, "walker", "textured", "319d0a7219e945d8213fe6b3380f894909753660c3b0a84a0522d6c8feb3cefa"),
    WeightsPin(
        1,
        "walker",
        "black",
        "ea6b1788917e64c7b7b68535d533679978e620a3448065beecaa373553a1f852",
        "retrained with the separation and concentration priors: the keypoints spread over the body "
        "instead of huddling at the hip",
    ),
    *(
        WeightsPin(
            2,
            domain,
            family,
            sha256,
            "retrained on the v1 datasets, which add the reference policies' frames: the black ones "
            "fine-tuned with equivariance and both priors, the textured ones distilled from them",
        )
        for domain, family, sha256 in (
            ("cheetah", "black", "fcf6bcdddfff6c6cd875585e3ac96661b8ae5f713892ab5651fe2e7b49935291"),
            ("walker", "black", "ba023855a1aa1f3e47ce7119647a707671f243068cd1b97022bd266ee4e6e955"),
            ("cheetah", "textured", "d295a0eb6c39faf758eb425dade421100bf26a1dda6c8057dd02ae58f8132c37"),
            ("walker", "textured", "d381a9cbe19179bbf388d80c0bf75a1edf744787bafad77ead3b14650115846c"),
        )
    ),
    *(
        WeightsPin(
            3,
            domain,
            "black",
            sha256,
            "retrained in two phases with a coverage prior (each true keypoint's nearest learned one "
            "pulled within reach) and an on-body term (the robot's pixels on black): every true "
            "keypoint within 5% of the width of a learned one, none off the body",
        )
        for domain, sha256 in (
            ("cheetah", "d5b3ae66de095902ed129a57a705f9bd14ee48e89789e24d504db1da95c20bd8"),
            ("walker", "dedec758820a7362ab301c24e6c1d214cbb7a510c9ac20546a33dbe2353f61eb"),
        )
    ),
)


def _v0(domain: str, observation: str, background: str, weights_sha256: str | None = None) -> TaskSpec:
    return TaskSpec(
        domain=domain,
        observation=observation,
        background=background,
        version=0,
        episode_steps=DOMAINS[domain].episode_steps,
        render=RenderSettings(camera=DOMAINS[domain].camera),
        textured_skybox_face=TEXTURED_SKYBOX_FACE,
        weights_sha256=weights_sha256,
    )


def declarations() -> tuple[TaskSpec, ...]:
    """Every task at every version: observations without weights at v0 on every domain and
    background, then each ``WEIGHTS`` pin on every background of its family."""
    specs = [
        _v0(domain, observation, background)
        for domain, (observation, provider), background in itertools.product(DOMAINS, PROVIDERS.items(), BACKGROUNDS)
        if not provider.needs_weights
    ]
    for pin, background in itertools.product(WEIGHTS, BACKGROUNDS.values()):
        if pin.domain in DOMAINS and background.detector_family == pin.family:
            learned = _v0(pin.domain, "learned-kp", background.name, pin.sha256)
            specs.append(dataclasses.replace(learned, version=pin.version))
    order = {name: i for i, name in enumerate(PROVIDERS)}
    backgrounds = {name: i for i, name in enumerate(BACKGROUNDS)}
    domains = {name: i for i, name in enumerate(DOMAINS)}
    return tuple(
        sorted(specs, key=lambda s: (domains[s.domain], order[s.observation], backgrounds[s.background], s.version))
    )


_ID = re.compile(r"^(?P<base>.+?)(?:-v(?P<version>\d+))?$")


def _unversioned(spec: TaskSpec) -> tuple[str, ...]:
    names = [f"{spec.domain}-{spec.observation}-{spec.background}"]
    if spec.background == DEFAULT_BACKGROUND:
        names.append(f"{spec.domain}-{spec.observation}")
    return tuple(names)


class Registry:
    """Task specs by canonical id, built once from declarations; looks ids up in any spelling."""

    def __init__(self, specs: Iterable[TaskSpec]) -> None:
        self.specs: dict[str, TaskSpec] = {}
        for task in specs:
            if task.id in self.specs:
                raise ValueError(f"task {task.id} is declared twice")
            self.specs[task.id] = task

    def list(self, all_versions: bool = False) -> list[str]:
        """Canonical ids of the newest version of every task (or of every version), in declaration order."""
        if all_versions:
            return list(self.specs)
        newest: dict[tuple[str, str, str], TaskSpec] = {}
        for task in self.specs.values():
            key = (task.domain, task.observation, task.background)
            if key not in newest or task.version > newest[key].version:
                newest[key] = task
        return [task.id for task in newest.values()]

    def spec(self, task_id: str) -> TaskSpec:
        """The spec of ``task_id`` in any of its spellings; an unknown id raises ``UnknownTaskError``
        naming the closest ones."""
        if not isinstance(task_id, str) or not task_id.removeprefix(f"{GYM_NAMESPACE}/"):
            raise UnknownTaskError(f"a kpbench task id is a non-empty string such as 'walker-joints', got {task_id!r}")
        task_id = task_id.removeprefix(f"{GYM_NAMESPACE}/")
        match = _ID.match(task_id)
        base, version = match["base"], match["version"]
        candidates = [s for s in self.specs.values() if base in _unversioned(s)]
        if version is not None:
            candidates = [s for s in candidates if s.version == int(version)]
        if candidates:
            return max(candidates, key=lambda s: s.version)
        known = sorted({name for s in self.specs.values() for name in (s.id, *_unversioned(s))})
        close = difflib.get_close_matches(task_id, known, n=3, cutoff=0.6)
        hint = f"did you mean {', '.join(repr(c) for c in close)}?" if close else "run `kpbench list` for all ids"
        raise UnknownTaskError(f"unknown kpbench task id {task_id!r}: {hint}")

    def newest(self, task: TaskSpec) -> TaskSpec:
        """The newest version of ``task``: the one its unversioned id names."""
        return self.spec(_unversioned(task)[0])


REGISTRY = Registry(declarations())


def list_tasks(all_versions: bool = False) -> list[str]:
    """Canonical ids of the newest version of every task (or of every version), in declaration
    order: domain, observation, background."""
    return REGISTRY.list(all_versions)


def spec(task_id: str) -> TaskSpec:
    """The spec of ``task_id``, in any of its spellings; unknown ids name the closest ones."""
    return REGISTRY.spec(task_id)


def newest(task: TaskSpec) -> TaskSpec:
    """The newest version of ``task``: the one its unversioned id names."""
    return REGISTRY.newest(task)


def heldout_twin(task: TaskSpec) -> TaskSpec | None:
    """The ``textured-heldout`` twin of a ``textured`` task (same robot, observation and version,
    backgrounds never trained on: the generalization track); None for other backgrounds."""
    if task.background != "textured":
        return None
    return spec(task.id.replace("-textured-", "-textured-heldout-"))


def observation_shape(task: TaskSpec | str) -> tuple[int, ...]:
    """The observation shape of a task, from its spec alone (no env, no detector run)."""
    return observation_space(task if isinstance(task, TaskSpec) else spec(task)).shape


def register_with_gymnasium() -> None:
    """Makes every id available as ``gymnasium.make("kpbench/<id>")``."""
    import gymnasium

    for task in REGISTRY.specs.values():
        if task.gym_id not in gymnasium.registry:
            gymnasium.register(
                id=task.gym_id,
                entry_point="kpbench.env:KeypointEnv",
                kwargs={"task_id": task.id},
                max_episode_steps=task.episode_steps,
            )


# Importing the registry makes its ids Gymnasium ids (it has imported Gymnasium by now); ``import
# kpbench`` alone defers this to Gymnasium's import (kpbench.gym_registration).
register_with_gymnasium()
IMPORTED = True  # kpbench.gym_registration: the registry is whole
