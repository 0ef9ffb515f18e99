"""The compact JSON form of a :class:`~asp_gym.core3d.FramesValidityTable` (a ``frames3d`` record's ``table``;
see :mod:`experts.dataset_format`).

The fields the flat table has (``variants``, ``reachable``, ``blocked_by``, ``neighbours``) keep their meaning;
``first_allowed`` gives way to ``grounded`` (per part 0/1), and the level adds ``level`` (``"frames3d"``),
``holder_blocked`` (per part K bitmasks of the parts whose holder blocks the variant), ``hold_budget`` and
``stability``, the :class:`~asp_gym.stability.StabilityFacts`: ``mass`` [kg] and ``com`` [mm] per part,
``is_bracket`` (0/1), ``joins`` (bitmasks), ``eps_mm``, ``patch_slots`` (R) and ``patches``, the non-empty
support rectangles as ``[part, supporter, slot, x0, x1, y0, y1]`` (supporter N is the table; every other slot
is NaN). Floats are written by ``json`` as their shortest repr, so they read back bit for bit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from experts.table_fields import bitmask_rows, mask_matrix

__all__ = ["frames_table_to_json", "frames_table_from_json"]

_MAX_PATCH_SLOTS = 64


def frames_table_to_json(table: Any) -> dict[str, Any]:
    """The compact JSON form of a FramesValidityTable (see the module docstring)."""
    n, k = table.reachable.shape
    return {
        "level": "frames3d",
        "variants": int(k),
        "reachable": [sum(1 << j for j in range(k) if table.reachable[a, j]) for a in range(n)],
        "blocked_by": [[int(b) for b in row] for row in table.blocked_by],
        "holder_blocked": [[int(b) for b in row] for row in table.holder_blocked],
        "neighbours": [int(x) for x in table.neighbours],
        "grounded": [int(bool(x)) for x in table.grounded],
        "hold_budget": int(table.hold_budget),
        "stability": _facts_to_json(table.stability),
    }


def _facts_to_json(facts: Any) -> dict[str, Any]:
    p = np.asarray(facts.patches)
    rects = [[int(i), int(j), int(r), *(float(v) for v in p[i, j, r])]
             for i, j, r in zip(*np.nonzero(~np.isnan(p[..., 0])), strict=True)]
    return {
        "mass": [float(m) for m in facts.mass],
        "com": [[float(v) for v in c] for c in facts.com],
        "is_bracket": [int(bool(b)) for b in facts.is_bracket],
        "joins": [int(j) for j in facts.joins],
        "eps_mm": float(facts.eps_mm),
        "patch_slots": int(p.shape[2]),
        "patches": rects,
    }


def frames_table_from_json(d: dict[str, Any]) -> Any:
    """Inverse of :func:`frames_table_to_json`.

    :raises ValueError: naming the first field that is missing or malformed.
    """
    from asp_gym.core3d import FramesValidityTable

    n, k, reach, blocked = bitmask_rows(d, ("neighbours", "grounded"), flags=("grounded",))
    holder = mask_matrix(d, "holder_blocked", n, k)
    budget = d.get("hold_budget")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 0:
        raise ValueError(f"field 'table.hold_budget': {budget!r} is not a non-negative integer")
    return FramesValidityTable(
        reachable=reach, blocked_by=blocked, holder_blocked=holder,
        neighbours=np.array(d["neighbours"], dtype=np.int64), grounded=np.array(d["grounded"], dtype=bool),
        stability=_facts_from_json(d.get("stability"), n), hold_budget=budget,
    )


def _numbers(v: Any, count: int, where: str) -> list[float]:
    if not isinstance(v, list) or len(v) != count or any(
            isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in v):
        raise ValueError(f"field 'table.stability.{where}': expected {count} finite numbers")
    return [float(x) for x in v]


def _facts_from_json(s: Any, n: int) -> Any:
    from asp_gym.stability import StabilityFacts

    if not isinstance(s, dict):
        raise ValueError("field 'table.stability': missing or not an object")
    mass = _numbers(s.get("mass"), n, "mass")
    com = s.get("com")
    if not isinstance(com, list) or len(com) != n:
        raise ValueError(f"field 'table.stability.com': expected {n} points [x, y, z]")
    com = [_numbers(c, 3, "com") for c in com]
    flags, joins = s.get("is_bracket"), s.get("joins")
    full = (1 << n) - 1
    for key, v, hi in (("is_bracket", flags, 1), ("joins", joins, full)):
        if not isinstance(v, list) or len(v) != n or any(
                isinstance(m, bool) or not isinstance(m, int) or m < 0 or (m > hi if key != "joins" else m & ~hi)
                for m in v):
            raise ValueError(f"field 'table.stability.{key}': expected {n} integers "
                             f"({'0/1' if key == 'is_bracket' else 'bitmasks over the parts'})")
    eps = _numbers([s.get("eps_mm")], 1, "eps_mm")[0]
    slots = s.get("patch_slots")
    if isinstance(slots, bool) or not isinstance(slots, int) or not 1 <= slots <= _MAX_PATCH_SLOTS:
        raise ValueError(f"field 'table.stability.patch_slots': {slots!r} is not an integer in "
                         f"[1, {_MAX_PATCH_SLOTS}]")
    patches = np.full((n, n + 1, slots, 4), np.nan)
    rects = s.get("patches")
    if not isinstance(rects, list) or len(rects) > n * (n + 1) * slots:
        raise ValueError("field 'table.stability.patches': expected a list of [part, supporter, slot, x0, x1, y0, y1]")
    for r in rects:
        if not isinstance(r, list) or len(r) != 7 or any(isinstance(x, bool) or not isinstance(x, int) for x in r[:3]) \
                or not (0 <= r[0] < n and 0 <= r[1] <= n and 0 <= r[2] < slots):
            raise ValueError("field 'table.stability.patches': an entry is not [part, supporter, slot, x0, x1, y0, y1] "
                             f"with part < {n}, supporter <= {n}, slot < {slots}")
        patches[r[0], r[1], r[2]] = _numbers(r[3:], 4, "patches")
    return StabilityFacts(mass=np.array(mass, dtype=np.float64), com=np.array(com, dtype=np.float64).reshape(n, 3),
                          is_bracket=np.array(flags, dtype=bool), joins=np.array(joins, dtype=np.int64),
                          patches=patches, eps_mm=eps)
