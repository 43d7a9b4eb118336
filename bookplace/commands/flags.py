"""The dataclass → argparse mapping shared by ``evaluate.py`` and ``train.py`` (CleanRL style).

Every field of an arguments dataclass becomes a flag ``--field-name`` whose help text is the
field's ``metadata["help"]`` and its default. Supported field types: ``bool`` (a switch), ``int``,
``float``, ``str``, ``Path``, ``X | None`` of those, and ``tuple[int, ...]`` / ``tuple[str, ...]``
(one or more values). A dataclass that rejects its values in ``__post_init__`` (ValueError) is
reported as a usage error: one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, NoReturn, get_type_hints

_SCALARS = (int, float, str, Path)


def _base(kind: Any) -> tuple[Any, bool]:
    """(element type, is a tuple) of a field type; ``X | None`` is X."""
    if typing.get_origin(kind) in (types.UnionType, typing.Union):
        args = [a for a in typing.get_args(kind) if a is not type(None)]
        if len(args) == 1:
            kind = args[0]
    if typing.get_origin(kind) is tuple:
        return typing.get_args(kind)[0], True
    return kind, False


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr and exit code 2 (argparse's own
    print the whole usage first); its subcommand parsers are of the same kind."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)

    def add_subparsers(self, **kwargs: Any) -> Any:
        kwargs.setdefault("parser_class", OneLineParser)
        return super().add_subparsers(**kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} (--help lists the flags)\n")


def add_dataclass_arguments(parser: argparse.ArgumentParser, cls: type) -> None:
    """One flag per field of ``cls`` (see the module docstring)."""
    hints = get_type_hints(cls)
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        kind, many = _base(hints[f.name])
        text = f.metadata.get("help", "")
        if kind is bool:
            parser.add_argument(flag, dest=f.name, action="store_true", help=text)
            continue
        if kind not in _SCALARS:
            raise TypeError(f"{cls.__name__}.{f.name}: no flag mapping for the type {hints[f.name]!r}")
        shown = " ".join(map(str, default)) if many and default else default
        help_ = f"{text} (default: {shown})" if text else f"(default: {shown})"
        if many:
            parser.add_argument(flag, dest=f.name, nargs="+", type=kind, default=list(default), help=help_)
        else:
            parser.add_argument(flag, dest=f.name, type=kind, default=default, help=help_)


def dataclass_values(ns: argparse.Namespace, cls: type) -> dict[str, Any]:
    """The parsed values of ``cls``'s fields, lists turned back into tuples."""
    hints = get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        value = getattr(ns, f.name)
        out[f.name] = tuple(value) if _base(hints[f.name])[1] and value is not None else value
    return out
