"""Configuration dataclasses as command-line flags: the one helper the CLI and the benchmarks share.

Every configuration in this project is a (frozen) dataclass whose docstring documents each field once,
as a ``:param name: text`` line. :func:`add_dataclass_arguments` turns the fields into ``--field-name``
flags of an :mod:`argparse` parser (help text from that docstring, defaults from the dataclass) and
:func:`dataclass_from_arguments` builds the dataclass back from the parsed namespace::

    parser = argparse.ArgumentParser()
    add_dataclass_arguments(parser, TrainConfig)
    config = dataclass_from_arguments(TrainConfig, parser.parse_args())

Supported field types: ``bool`` (``--flag`` / ``--no-flag``), ``int``, ``float``, ``str``, each optionally
``| None`` (the words ``none`` or ``null`` give None), and ``tuple[int, ...]`` / ``tuple[float, ...]`` /
``tuple[str, ...]`` (one or more values). A field whose metadata has ``"choices"`` is checked against
them. Fields of other types (nested dataclasses) must be listed in ``exclude``.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import types
import typing
from collections.abc import Iterable
from typing import Any

__all__ = ["add_dataclass_arguments", "dataclass_from_arguments", "dataclass_changes", "field_help", "int_at_least",
           "float_in"]

_PARAM = re.compile(r":param (\w+):\s*(.*?)(?=\n\s*:param |\n\s*\n|\Z)", re.S)


def field_help(cls: type) -> dict[str, str]:
    """``{field: help}`` from the ``:param name: text`` lines of ``cls``'s docstring."""
    doc = cls.__doc__ or ""
    return {m.group(1): " ".join(m.group(2).split()) for m in _PARAM.finditer(doc)}


def int_at_least(lo: int):
    """An argparse ``type`` for integers ``>= lo``: anything else is a usage error naming the bound.

    :param lo: the smallest accepted value.
    """

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"{value} must be >= {lo}")
        return value

    parse.__name__ = "int"
    return parse


def float_in(lo: float, hi: float):
    """An argparse ``type`` for finite numbers in ``[lo, hi]`` (``nan`` and ``inf`` are refused).

    :param lo: the smallest accepted value.
    :param hi: the largest accepted value.
    """

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not lo <= value <= hi:  # False for nan
            raise argparse.ArgumentTypeError(f"{text} must be a number in [{lo:g}, {hi:g}]")
        return value

    parse.__name__ = "float"
    return parse


def _none_or(conv):
    def parse(text: str):
        return None if text.strip().lower() in ("none", "null") else conv(text)

    parse.__name__ = getattr(conv, "__name__", "value")
    return parse


def _unwrap(tp) -> tuple[Any, bool]:
    """``(inner type, optional?)`` of ``X`` or ``X | None``."""
    args = typing.get_args(tp)
    if (typing.get_origin(tp) in (typing.Union, types.UnionType)) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            return rest[0], True
    return tp, False


def _flag(prefix: str, name: str) -> str:
    return "--" + (prefix + name).replace("_", "-")


def _dest(prefix: str, name: str) -> str:
    return (prefix + name).replace("-", "_")


def add_dataclass_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup, cls: type, *,
                            prefix: str = "", exclude: Iterable[str] = (),
                            defaults: dict[str, Any] | None = None, only_given: bool = False) -> None:
    """Add one ``--<prefix><field>`` flag per field of dataclass ``cls`` to ``parser``.

    :param parser: an argparse parser or argument group.
    :param cls: the configuration dataclass.
    :param prefix: prepended to every flag and destination (e.g. ``"validity_"``), to keep two
        dataclasses with a common field name apart.
    :param exclude: field names to leave out (they keep the dataclass default, or are set by the caller).
    :param defaults: defaults that replace the dataclass's own in this parser (e.g. a shorter budget for
        a demo).
    :param only_given: flags the user did not give stay out of the namespace (read them back with
        :func:`dataclass_changes`), for options that change a preset rather than the dataclass defaults.
    :raises TypeError: for a field type the helper cannot map to a flag (name it in ``exclude``).
    """
    hints = typing.get_type_hints(cls)
    helps = field_help(cls)
    skip = set(exclude)
    over = dict(defaults or {})
    for f in dataclasses.fields(cls):
        if f.name in skip or not f.init:
            continue
        tp, optional = _unwrap(hints[f.name])
        if f.name in over:
            default = over[f.name]
        elif f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = None
        text = helps.get(f.name) or f.metadata.get("help", "")
        kw: dict[str, Any] = {"dest": _dest(prefix, f.name), "default": default,
                              "help": text + " (default: %(default)s)"}
        if only_given:
            kw["default"] = argparse.SUPPRESS
            kw["help"] = text + " (default: from the preset)"
            default = None
        if f.metadata.get("choices"):
            kw["choices"] = tuple(f.metadata["choices"])
        origin = typing.get_origin(tp)
        if tp is bool:
            kw.pop("choices", None)
            parser.add_argument(_flag(prefix, f.name), action=argparse.BooleanOptionalAction, **kw)
        elif tp in (int, float, str):
            parser.add_argument(_flag(prefix, f.name), type=_none_or(tp) if optional else tp,
                                metavar=f.name.upper() if "choices" not in kw else None, **kw)
        elif origin is tuple and typing.get_args(tp)[-1] is Ellipsis and typing.get_args(tp)[0] in (int, float, str):
            if default is not None:
                kw["default"] = list(default)
            parser.add_argument(_flag(prefix, f.name), type=typing.get_args(tp)[0], nargs="+", **kw)
        else:
            raise TypeError(f"add_dataclass_arguments: field {cls.__name__}.{f.name} has type {hints[f.name]!r}, "
                            f"which has no command-line form; pass exclude=({f.name!r},)")


def dataclass_changes(cls: type, namespace: argparse.Namespace, *, prefix: str = "",
                      exclude: Iterable[str] = ()) -> dict[str, Any]:
    """``{field: value}`` of the flags of ``cls`` present in ``namespace`` (see ``only_given``)."""
    hints = typing.get_type_hints(cls)
    skip = set(exclude)
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        dest = _dest(prefix, f.name)
        if f.name in skip or not f.init or not hasattr(namespace, dest):
            continue
        value = getattr(namespace, dest)
        tp, _ = _unwrap(hints[f.name])
        if typing.get_origin(tp) is tuple and value is not None:
            value = tuple(value)
        out[f.name] = value
    return out


def dataclass_from_arguments(cls: type, namespace: argparse.Namespace, *, prefix: str = "",
                             exclude: Iterable[str] = (), **fixed: Any):
    """Build ``cls`` from a namespace parsed with :func:`add_dataclass_arguments` (same ``prefix``/``exclude``).

    :param fixed: values for fields that have no flag (or override the parsed ones).
    """
    kw = dataclass_changes(cls, namespace, prefix=prefix, exclude=exclude)
    kw.update(fixed)
    return cls(**kw)
