"""Every public function, class and method of kpbench says in a docstring what it is or returns
(an override may inherit its base's)."""

import importlib
import inspect
import pkgutil

import kpbench


def _modules():
    for info in pkgutil.walk_packages(kpbench.__path__, "kpbench."):
        yield importlib.import_module(info.name)


def _public(module):
    for name, value in vars(module).items():
        if name.startswith("_") or getattr(value, "__module__", None) != module.__name__:
            continue
        if inspect.isfunction(value):
            yield f"{module.__name__}.{name}", value
        elif inspect.isclass(value):
            yield f"{module.__name__}.{name}", value
            for attribute, member in vars(value).items():
                member = member.fget if isinstance(member, property) else getattr(member, "__func__", member)
                if not attribute.startswith("_") and inspect.isfunction(member):
                    yield f"{module.__name__}.{name}.{attribute}", getattr(value, attribute)


def test_every_public_api_has_a_docstring():
    missing = sorted(
        qualified for module in _modules() for qualified, value in _public(module) if not inspect.getdoc(value)
    )
    assert not missing, f"{len(missing)} without a docstring:\n" + "\n".join(missing)
