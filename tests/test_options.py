import argparse
import dataclasses

import pytest

from kpbench import options
from kpbench.options import option


@dataclasses.dataclass(frozen=True)
class Example:
    data: str = option(help="input file", path=True)
    batch_size: int = option(32, help="rows per batch (default %(default)s)")
    rate: float = option(1e-4, help="a rate")
    kind: str = option("a", help="which", choices=("a", "b"))
    fast: bool = option(False, help="go fast")
    start: str | None = option(None, help="a folder to start from", metavar="DIR", path=True)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="example")
    options.add_arguments(parser, Example)
    return parser


def test_each_field_is_an_option_with_its_default_and_help():
    parser = _parser()
    example = options.from_namespace(Example, parser.parse_args(["--data", "x.h5"]))
    assert example == Example(data="x.h5")
    parsed = parser.parse_args(["--data", "x", "--batch-size", "8", "--rate", "0.5", "--kind", "b", "--fast"])
    assert options.from_namespace(Example, parsed) == Example("x", 8, 0.5, "b", True)
    assert "rows per batch (default 32)" in parser.format_help() and "--start DIR" in parser.format_help()
    with pytest.raises(SystemExit):
        parser.parse_args([])  # --data has no default: required
    with pytest.raises(SystemExit):
        parser.parse_args(["--data", "x", "--kind", "c"])


def test_the_command_line_gives_the_fields_off_their_defaults_and_parses_back(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    example = Example(str(tmp_path / "in" / "x.h5"), batch_size=8, fast=True, start="/elsewhere/run")
    command = options.command_line(["example"], example)
    assert command == "example --data in/x.h5 --batch-size 8 --fast --start run"
    back = options.from_namespace(Example, _parser().parse_args(command.split()[1:]))
    assert back == dataclasses.replace(example, data="in/x.h5", start="run")
    assert options.recorded(example) == {**dataclasses.asdict(example), "data": "in/x.h5", "start": "run"}


def test_a_path_with_a_space_is_quoted():
    assert options.command_line(["example"], Example("my data.h5")) == "example --data 'my data.h5'"


def test_a_flag_must_default_to_off():
    @dataclasses.dataclass(frozen=True)
    class Bad:
        on: bool = option(True, help="on")

    with pytest.raises(TypeError, match="must default to False"):
        options.add_arguments(argparse.ArgumentParser(), Bad)
