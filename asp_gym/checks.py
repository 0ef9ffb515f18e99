"""Field checks of the configuration dataclasses, written once: integers, finite numbers, flags, choices.

Every configuration dataclass checks its fields in ``__post_init__`` with these helpers, so that a wrong
value gives the same one-line :class:`ValueError` everywhere, naming ``Class.field`` and the accepted
range::

    check_int("RLConfig.n_steps", 1.5, lo=1)          # ValueError: RLConfig.n_steps=1.5: must be an integer >= 1
    check_float("RLConfig.gamma", nan, lo=0.0, hi=1.0)  # ValueError: ... must be a finite number in [0, 1]

Nothing is coerced: a bool is not an integer or a number, a float is not an integer even when it is whole
(``64.0``), a string is not a number, and NaN and infinities are refused. NumPy integer and float scalars
are accepted (they are what arrays yield).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from typing import Any

import numpy as np

__all__ = ["check_int", "check_float", "check_bool", "check_choice"]


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _num(v: float) -> str:
    return str(v) if isinstance(v, numbers.Integral) else f"{v:g}"


def _range(lo: float | None, hi: float | None, lo_open: bool = False, hi_open: bool = False) -> str:
    if lo is not None and hi is not None:
        return f" in {'(' if lo_open else '['}{_num(lo)}, {_num(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f" {'>' if lo_open else '>='} {_num(lo)}"
    if hi is not None:
        return f" {'<' if hi_open else '<='} {_num(hi)}"
    return ""


def _fail(where: str, value: Any, what: str, optional: bool, hint: str) -> ValueError:
    tail = " (or None)" if optional else ""
    return ValueError(f"{where}={_show(value)}: must be {what}{tail}" + (f"; {hint}" if hint else ""))


def check_int(where: str, value: Any, lo: int | None = None, hi: int | None = None, *, optional: bool = False,
              hint: str = "") -> None:
    """Raise ValueError unless ``value`` is an integer (not a bool, not a float) in ``[lo, hi]``.

    :param where: what is checked, for the message (``"Class.field"``).
    :param value: the value.
    :param lo: smallest accepted value (None: no bound).
    :param hi: largest accepted value (None: no bound).
    :param optional: None is accepted too.
    :param hint: how to fix it, appended to the message.
    """
    if optional and value is None:
        return
    what = "an integer" + _range(lo, hi)
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _fail(where, value, what, optional, hint)
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise _fail(where, value, what, optional, hint)


def check_float(where: str, value: Any, lo: float | None = None, hi: float | None = None, *,
                lo_open: bool = False, hi_open: bool = False, optional: bool = False, hint: str = "") -> None:
    """Raise ValueError unless ``value`` is a finite real number (an int is one; a bool or a string is not)
    in the range from ``lo`` to ``hi``.

    :param where: what is checked, for the message (``"Class.field"``).
    :param value: the value.
    :param lo: lower bound (None: none).
    :param hi: upper bound (None: none).
    :param lo_open: ``lo`` itself is refused.
    :param hi_open: ``hi`` itself is refused.
    :param optional: None is accepted too.
    :param hint: how to fix it, appended to the message.
    """
    if optional and value is None:
        return
    what = "a finite number" + _range(lo, hi, lo_open, hi_open)
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise _fail(where, value, what, optional, hint)
    if lo is not None and (value <= lo if lo_open else value < lo):
        raise _fail(where, value, what, optional, hint)
    if hi is not None and (value >= hi if hi_open else value > hi):
        raise _fail(where, value, what, optional, hint)


def check_bool(where: str, value: Any) -> None:
    """Raise ValueError unless ``value`` is True or False (not 0, 1 or a string).

    :param where: what is checked, for the message (``"Class.field"``).
    :param value: the value.
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{where}={_show(value)}: must be True or False")


def check_choice(where: str, value: Any, choices: Iterable[Any]) -> None:
    """Raise ValueError unless ``value`` is one of ``choices``.

    :param where: what is checked, for the message (``"Class.field"``).
    :param value: the value.
    :param choices: the accepted values.
    """
    choices = tuple(choices)
    try:
        ok = value in choices
    except TypeError:  # an unhashable or uncomparable value
        ok = False
    if not ok:
        raise ValueError(f"{where}={_show(value)}: is not one of {choices}")
