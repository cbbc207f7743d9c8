"""Task definitions, one module per domain, in the style of ``dm_control/suite``.

Each module here fills one ``kpbench.domain.Domain`` record named ``DOMAIN``: the dm_control task
whose dynamics and reward it uses, the joints of its ``joints`` observation, its ground-truth
keypoints, its camera and floor. ``DOMAINS`` collects every module of this package that declares
one, so a new domain is one new module (see "Adding a domain" in the README).
"""

from __future__ import annotations

import importlib
import pkgutil

from kpbench.domain import Domain


def _declared() -> dict[str, Domain]:
    domains = {}
    for module in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        domain = getattr(importlib.import_module(f"{__name__}.{module.name}"), "DOMAIN", None)
        if isinstance(domain, Domain):
            if domain.name in domains:
                raise ValueError(f"two modules in {__name__} declare domain {domain.name!r}")
            domains[domain.name] = domain
    return domains


DOMAINS: dict[str, Domain] = _declared()
