"""Task specs, the id grammar, and the registry built from declarations.

Ids read ``{domain}-{obs}[-{background}][-vN]``. No background means ``black``; no version means
the newest, as in Gymnasium. Anything that can change a score lives in ``TaskSpec``; changing it
means a new version, declared in ``VERSIONS``, while old versions stay loadable.
"""

from __future__ import annotations

import dataclasses
import difflib
import re

from kpbench.backgrounds import BACKGROUNDS, TEXTURED_SKYBOX_FACE
from kpbench.errors import UnknownTaskError
from kpbench.observations import PROVIDERS
from kpbench.rendering import RenderSettings
from kpbench.tasks import DOMAINS

DEFAULT_BACKGROUND = "black"
GYM_NAMESPACE = "kpbench"


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """One benchmark task at one version."""

    domain: str
    observation: str
    background: str
    version: int
    episode_steps: int
    render: RenderSettings
    textured_skybox_face: int
    detector: str | None = None  # sha256 of the learned-kp detector's weights
    include_confidence: bool = False  # learned-kp: the K confidences follow the velocities

    @property
    def id(self) -> str:
        """Canonical id: the background is left out when it is the default, black."""
        background = "" if self.background == DEFAULT_BACKGROUND else f"-{self.background}"
        return f"{self.domain}-{self.observation}{background}-v{self.version}"

    @property
    def gym_id(self) -> str:
        return f"{GYM_NAMESPACE}/{self.id}"

    def describe(self) -> dict:
        """The spec as plain data, for ``kpbench info`` and for results files."""
        return {"id": self.id, **dataclasses.asdict(self)}


# Version history. Each entry: the version number and what it fixes for every task it declares,
# including the sha256 of each shipped learned-kp detector ("{domain}-{Background.detector}").
# ``tasks`` limits an entry to the tasks it changes ("{domain}-{observation}-{background}"), as
# Gymnasium versions each environment on its own; the others keep their newest earlier version.
_V0 = dict(
    episode_steps=1000,
    render=RenderSettings(),
    textured_skybox_face=TEXTURED_SKYBOX_FACE,
    detectors={
        "cheetah-black": "911bb6a98dc1d3165881e184920c50633518f6bc20e69af1c344358bdeab429b",
        "walker-black": "65409c1fcb1899935c5e11b25c13a69c45561a2f71eb9198a56b5e749d59459e",
        "cheetah-textured": "1ec8873bced0e963ceb67de13f4d587279848a557f659c4a0fb5eb04c157d32e",
        "walker-textured": "319d0a7219e945d8213fe6b3380f894909753660c3b0a84a0522d6c8feb3cefa",
    },
)
VERSIONS = {
    0: _V0,
    # walker-black retrained with the separation and concentration priors: its keypoints spread
    # over the body instead of huddling at the hip (quality in the shipped model card).
    1: dict(
        _V0,
        tasks=("walker-learned-kp-black",),
        detectors={
            **_V0["detectors"],
            "walker-black": "ea6b1788917e64c7b7b68535d533679978e620a3448065beecaa373553a1f852",
        },
    ),
    # Every detector retrained on the v1 datasets, which add the reference policies' frames
    # (issue 12): the black ones fine-tuned with equivariance and both priors, the textured ones
    # distilled from them. Scores on the policy split, held-out textures and default in the cards.
    2: dict(
        _V0,
        tasks=tuple(f"{domain}-learned-kp-{background}" for domain in DOMAINS for background in BACKGROUNDS),
        detectors={
            "cheetah-black": "fcf6bcdddfff6c6cd875585e3ac96661b8ae5f713892ab5651fe2e7b49935291",
            "walker-black": "ba023855a1aa1f3e47ce7119647a707671f243068cd1b97022bd266ee4e6e955",
            "cheetah-textured": "d295a0eb6c39faf758eb425dade421100bf26a1dda6c8057dd02ae58f8132c37",
            "walker-textured": "d381a9cbe19179bbf388d80c0bf75a1edf744787bafad77ead3b14650115846c",
        },
    ),
}

_ID = re.compile(r"^(?P<base>.+?)(?:-v(?P<version>\d+))?$")


def _declare() -> dict[str, TaskSpec]:
    specs = {}
    for version, settings in VERSIONS.items():
        settings = dict(settings)
        pins = settings.pop("detectors")
        declared = settings.pop("tasks", None)
        for domain in DOMAINS:
            for observation, provider in PROVIDERS.items():
                for background in BACKGROUNDS:
                    if declared is not None and f"{domain}-{observation}-{background}" not in declared:
                        continue
                    detector = pins.get(f"{domain}-{BACKGROUNDS[background].detector}")
                    detector = detector if provider.needs_detector else None
                    spec = TaskSpec(domain, observation, background, version, detector=detector, **settings)
                    specs[spec.id] = spec
    return specs


REGISTRY: dict[str, TaskSpec] = _declare()


def rebuild() -> None:
    """Re-declares the task matrix after an observation provider was added."""
    REGISTRY.clear()
    REGISTRY.update(_declare())


def _unversioned(spec: TaskSpec) -> tuple[str, ...]:
    names = [f"{spec.domain}-{spec.observation}-{spec.background}"]
    if spec.background == DEFAULT_BACKGROUND:
        names.append(f"{spec.domain}-{spec.observation}")
    return tuple(names)


def list_tasks(all_versions: bool = False) -> list[str]:
    """Canonical ids of the newest version of every task (or of every version), in declaration
    order: domain, observation, background."""
    if all_versions:
        return list(REGISTRY)
    newest: dict[tuple[str, str, str], TaskSpec] = {}
    for task in REGISTRY.values():
        key = (task.domain, task.observation, task.background)
        if key not in newest or task.version > newest[key].version:
            newest[key] = task
    return [task.id for task in newest.values()]


def newest(task: TaskSpec) -> TaskSpec:
    """The newest version of ``task``: the one its unversioned id names."""
    return spec(_unversioned(task)[0])


def spec(task_id: str) -> TaskSpec:
    """The spec of ``task_id``, in any of its spellings; unknown ids name the closest ones."""
    task_id = task_id.removeprefix(f"{GYM_NAMESPACE}/")
    match = _ID.match(task_id)
    base, version = match["base"], match["version"]
    candidates = [s for s in REGISTRY.values() if base in _unversioned(s)]
    if version is not None:
        candidates = [s for s in candidates if s.version == int(version)]
    if candidates:
        return max(candidates, key=lambda s: s.version)
    known = sorted({name for s in REGISTRY.values() for name in (s.id, *_unversioned(s))})
    close = difflib.get_close_matches(task_id, known, n=3, cutoff=0.6)
    hint = f"did you mean {', '.join(repr(c) for c in close)}?" if close else "run `kpbench list` for all ids"
    raise UnknownTaskError(f"unknown kpbench task id {task_id!r}: {hint}")


def register_with_gymnasium() -> None:
    """Makes every id available as ``gymnasium.make("kpbench/<id>")``."""
    import gymnasium

    for task in REGISTRY.values():
        if task.gym_id not in gymnasium.registry:
            gymnasium.register(
                id=task.gym_id,
                entry_point="kpbench.env:KeypointEnv",
                kwargs={"task_id": task.id},
                max_episode_steps=task.episode_steps,
            )
