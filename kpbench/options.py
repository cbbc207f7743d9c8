"""Dataclass fields as command-line options: a field declares its default and help once, and
argparse, the function that takes the dataclass and the record of a run all read that one
declaration (``--batch-size`` is field ``batch_size``)."""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import types
import typing
from typing import Any

from kpbench.fileio import portable_path


def option(default: Any = dataclasses.MISSING, *, help: str, path: bool = False, **argparse_kwargs: Any) -> Any:
    """A dataclass field that is also the option ``--NAME``: ``help`` may use ``%(default)s``;
    ``path`` marks a file or folder, recorded portably (``kpbench.fileio.portable_path``);
    ``argparse_kwargs`` (``choices``, ``metavar``) go to ``add_argument``. No default: required."""
    metadata = {"help": help, "path": path, "argparse": argparse_kwargs}
    return dataclasses.field(default=default, metadata=metadata)


def flag(field: dataclasses.Field) -> str:
    """The option that sets ``field``: ``--batch-size`` for ``batch_size``."""
    return "--" + field.name.replace("_", "-")


def _value_type(annotation: Any) -> type:
    """``int`` for ``int`` and for ``int | None``."""
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        (kind,) = [a for a in typing.get_args(annotation) if a is not type(None)]
        return kind
    return annotation


def add_arguments(parser: argparse.ArgumentParser, cls: type) -> None:
    """Adds one option per field of dataclass ``cls`` to ``parser``: booleans as flags that set
    them, fields without a default as required options."""
    hints = typing.get_type_hints(cls)
    for field in dataclasses.fields(cls):
        kind = _value_type(hints[field.name])
        kwargs = {"help": field.metadata["help"], **field.metadata["argparse"]}
        if kind is bool:
            if field.default is not False:
                raise TypeError(f"{cls.__name__}.{field.name}: a flag field must default to False")
            parser.add_argument(flag(field), action="store_true", **kwargs)
        elif field.default is dataclasses.MISSING:
            parser.add_argument(flag(field), type=kind, required=True, **kwargs)
        else:
            parser.add_argument(flag(field), type=kind, default=field.default, **kwargs)


def from_namespace(cls: type, args: argparse.Namespace) -> Any:
    """The ``cls`` instance that the options ``add_arguments`` added were parsed into."""
    return cls(**{field.name: getattr(args, field.name) for field in dataclasses.fields(cls)})


def recorded(instance: Any) -> dict[str, Any]:
    """The fields of dataclass ``instance`` as a record keeps them: paths made portable."""
    record = dataclasses.asdict(instance)
    for field in dataclasses.fields(instance):
        if field.metadata.get("path") and record[field.name] is not None:
            record[field.name] = portable_path(record[field.name])
    return record


def command_line(words: list[str], instance: Any) -> str:
    """The command that reproduces ``instance``: ``words`` (the program and its subcommands) and
    the option of every required field or field off its default, in field order, paths portable."""
    parts = list(words)
    record = recorded(instance)
    for field in dataclasses.fields(instance):
        value = getattr(instance, field.name)
        if field.default is not dataclasses.MISSING and value == field.default:
            continue
        if isinstance(value, bool):
            parts.append(flag(field))  # a flag: on, since off is its default
        else:
            parts += [flag(field), str(record[field.name])]
    return shlex.join(parts)
