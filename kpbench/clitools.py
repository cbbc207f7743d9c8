"""What the command modules share: benchmarks (``kpbench bench NAME``: a table, ``--json``) and
the walk over every (sub)command."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable

Run = Callable[[argparse.Namespace], None]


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
