"""What the command modules share: benchmarks (``kpbench bench NAME``: a table, ``--json``), and
the deprecated spellings that keep working for a version."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable

Run = Callable[[argparse.Namespace], None]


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


def deprecated(run: Run, old: str, new: str) -> Run:
    """``run`` behind a one-line notice on stderr that ``old`` is now spelled ``new``."""

    def run_deprecated(args: argparse.Namespace) -> None:
        print(f"kpbench: `{old}` is deprecated and goes in the next version; use `{new}`", file=sys.stderr)
        run(args)

    return run_deprecated


def deprecated_help(new: str) -> str:
    """The help line of a deprecated spelling of ``new``."""
    return f"deprecated spelling of `{new}`"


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

    def add_old_spelling(self, commands: argparse._SubParsersAction, name: str, old: str) -> None:
        """Adds ``name`` to ``commands`` (spelled in full: ``old``), the same benchmark behind a
        deprecation notice."""
        new = f"kpbench bench {self.name}"
        parser = commands.add_parser(name, help=deprecated_help(new), description=self.description)
        self.add_options(parser)
        parser.set_defaults(run=deprecated(self.run, old, new))
