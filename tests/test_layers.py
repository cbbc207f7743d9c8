"""Data flows one way: every kpbench module imports only from its own unit or from units on a
lower floor (README, "How the code is laid out"). An import that reaches up fails here."""

import ast
from pathlib import Path

import kpbench
import kpbench.tasks

# unit -> floor. A unit is a top-level module of kpbench or one of its packages.
FLOORS = {
    **dict.fromkeys(("errors", "version", "spec", "domain", "camera", "lazy"), 0),
    **dict.fromkeys(("fileio", "software", "actions", "glbackend", "tasks", "architecture"), 1),
    "gym_registration": 1,  # imports the registry only when Gymnasium is imported, by name
    **dict.fromkeys(("timing", "media", "rendering", "options", "clitools"), 2),
    **dict.fromkeys(("backgrounds", "robot"), 3),
    "observations": 4,
    "registry": 5,
    "env": 6,
    "aligned": 7,  # several providers of one env
    "workers": 7,  # the two ends of the async vector env's worker processes
    "vector": 8,
    **dict.fromkeys(("loops", "rollout"), 9),  # timed env loops of the benches; episodes as pictures
    "evaluation": 9,  # policies run on vector envs: the episode loop, the seed plan, the ONNX runner
    **dict.fromkeys(("datasets", "rl", "bench"), 10),  # consumers of envs
    **dict.fromkeys(("detector", "scoring"), 11),  # detector training reads datasets; scoring runs policies
    "env_cli": 12,
    "cli": 13,  # assembles every package's commands
}


def _unit(module: str) -> str:
    return module.split(".")[1] if module.startswith("kpbench.") else ""


def _modules():
    root = Path(kpbench.__file__).parent
    for path in sorted(root.rglob("*.py")):
        if "shipped" not in path.parts and path != root / "__init__.py":
            yield ".".join(("kpbench", *path.relative_to(root).with_suffix("").parts)).removesuffix(".__init__"), path
    for path in sorted(Path(kpbench.tasks.__file__).parent.glob("*.py")):
        yield f"kpbench.tasks.{path.stem}".removesuffix(".__init__"), path


def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module == "kpbench":
            found |= {f"kpbench.{alias.name}" for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return {name for name in found if name.startswith("kpbench.") or name == "kpbench"}


def test_every_unit_has_a_floor():
    units = {_unit(module) for module, _ in _modules()}
    assert units <= set(FLOORS), sorted(units - set(FLOORS))


def test_no_import_reaches_up():
    upward = []
    for module, path in _modules():
        unit = _unit(module)
        for name in _imports(path):
            target = _unit(name)
            if name == "kpbench" and FLOORS[unit] < FLOORS["bench"]:
                upward.append(f"{module} imports the kpbench package (everything); import the module it needs")
            elif target in FLOORS and target != unit and FLOORS[target] >= FLOORS[unit]:
                upward.append(f"{module} (floor {FLOORS[unit]}) imports {name} (floor {FLOORS[target]})")
    assert not upward, "\n".join(upward)
