"""What the command modules share: benchmarks (``kpbench bench NAME``: a table, ``--json``) and
the walk over every (sub)command."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable, Sequence

Run = Callable[[argparse.Namespace], None]


class LazyChoices(Sequence[str]):
    """An option's choices, named by ``names()`` only when a parse needs them (to check a value, or
    to list them in an error), so that declaring the option, and ``--help``, imports nothing. The
    option needs a ``metavar`` and no ``help``: argparse lists, and so computes, the choices in the
    usage line of an option without a metavar and in the help line of an option with help (say
    what the default is in the command's description instead)."""

    def __init__(self, names: Callable[[], Sequence[str]]) -> None:
        self._names = names
        self._loaded: tuple[str, ...] | None = None

    def _choices(self) -> tuple[str, ...]:
        if self._loaded is None:
            self._loaded = tuple(self._names())
        return self._loaded

    def __getitem__(self, index):  # type: ignore[override]
        return self._choices()[index]

    def __len__(self) -> int:
        return len(self._choices())

    def __contains__(self, value: object) -> bool:
        return value in self._choices()


def domain_names() -> list[str]:
    """The robots' names (``kpbench.tasks``), for ``LazyChoices``."""
    from kpbench.tasks import DOMAINS

    return list(DOMAINS)


def command_paths(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()) -> list[list[str]]:
    """Every (sub)command of ``parser``, as the words that name it (``["data", "verify"]``)."""
    paths = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                paths.append([*prefix, name])
                paths.extend(command_paths(sub, (*prefix, name)))
    return paths


def add_json_option(parser: argparse.ArgumentParser, what: str = "results") -> None:
    """Adds ``--json FILE``: also write the ``what`` as JSON."""
    parser.add_argument("--json", metavar="FILE", help=f"also write the {what} as JSON")


def print_table(table: str, json_path: str | None, write_json: Callable[[str], None]) -> None:
    """Prints a benchmark's ``table``; with ``json_path``, writes its JSON there by ``write_json``
    and says so."""
    print(table)
    if json_path:
        write_json(json_path)
        print(f"wrote {json_path}")


@dataclasses.dataclass(frozen=True)
class Benchmark:
    """``kpbench bench NAME``: its help, description, options (``add_options(parser)``) and run."""

    name: str
    help: str
    description: str
    add_options: Callable[[argparse.ArgumentParser], None]
    run: Run

    def add_to(self, benchmarks: argparse._SubParsersAction) -> None:
        """Adds it to ``kpbench bench``."""
        parser = benchmarks.add_parser(self.name, help=self.help, description=self.description)
        self.add_options(parser)
        parser.set_defaults(run=self.run)
