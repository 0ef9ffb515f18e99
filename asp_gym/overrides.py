"""The one override rule: keyword changes of a configuration dataclass, checked by field name.

Every public entry point that takes a configuration also takes ``**changes`` of its fields and applies
them with :func:`with_changes`, so that an option is given the same way everywhere::

    fit_feasibility(records, config, keep_rate=0.98, flow={"num_layers": 8})
    generate_dataset(path, 1000, seed=3, infeasible_fraction=0.2)

The rule: each name must be a field of the configuration (else a one-line :class:`ValueError` naming the
entry point, the unknown name, the closest field and every field); the fields are replaced with
:func:`dataclasses.replace`, so ``__post_init__`` checks every value again; a field that holds a
dataclass takes either an instance (replacing it) or a mapping of changes of its own fields (applied by
the same rule, on the current value). The configuration given is never modified: configurations are
frozen, and a new one is returned.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping
from typing import Any, TypeVar

__all__ = ["with_changes"]

T = TypeVar("T")


def with_changes(config: T, changes: Mapping[str, Any], *, where: str) -> T:
    """``config`` with the fields named in ``changes`` replaced (``config`` itself when there are none).

    :param config: a dataclass instance (a frozen configuration).
    :param changes: ``{field: value}``; a field holding a dataclass accepts an instance, or a mapping of
        changes of that dataclass's fields.
    :param where: the entry point, for the message (``"fit_feasibility"``).
    :raises ValueError: for a name that is no field of ``config``, or a value its checks refuse.
    :raises TypeError: when ``config`` is no dataclass instance (a bug of the caller).
    """
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        raise TypeError(f"{where}: with_changes needs a dataclass instance, got {type(config).__name__}")
    if not changes:
        return config
    names = [f.name for f in dataclasses.fields(config) if f.init]
    unknown = [k for k in changes if k not in names]
    if unknown:
        raise ValueError(_unknown_message(where, type(config).__name__, unknown, names))
    resolved: dict[str, Any] = {}
    for name, value in changes.items():
        current = getattr(config, name)
        if isinstance(value, Mapping) and dataclasses.is_dataclass(current) and not isinstance(current, type):
            value = with_changes(current, value, where=f"{where}, {name}")
        resolved[name] = value
    return dataclasses.replace(config, **resolved)


def _unknown_message(where: str, cls: str, unknown: list[str], names: list[str]) -> str:
    """One line: the unknown names, the field the first is likely meant to be (the first field that holds
    it, else the closest by :mod:`difflib`), and every field."""
    first = str(unknown[0])
    close = [n for n in names if len(first) >= 3 and first in n][:1] or difflib.get_close_matches(first, names, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    what = "option" if len(unknown) == 1 else "options"
    return (f"{where}: unknown {what} {', '.join(repr(k) for k in unknown)}{hint}; the options are the fields "
            f"of {cls}: {', '.join(names)}")
