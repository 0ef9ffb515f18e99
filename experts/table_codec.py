"""The compact JSON form of a :class:`~asp_gym.core.ValidityTable`, as a dataset record stores it (field
``table``; see :mod:`experts.dataset_format`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from asp_gym.assembly import MAX_ASSEMBLY_PARTS
from asp_gym.core import ValidityTable
from experts.dataset_format import MAX_VARIANTS

__all__ = ["table_to_json", "table_from_json"]


def table_to_json(table: ValidityTable) -> dict[str, Any]:
    """The compact JSON form of a validity table (see the module docstring)."""
    n, k = table.reachable.shape
    return {
        "variants": int(k),
        "reachable": [sum(1 << j for j in range(k) if table.reachable[a, j]) for a in range(n)],
        "blocked_by": [[int(b) for b in row] for row in table.blocked_by],
        "neighbours": [int(x) for x in table.neighbours],
        "first_allowed": [int(bool(x)) for x in table.first_allowed],
    }


def table_from_json(d: dict[str, Any]) -> ValidityTable:
    """Inverse of :func:`table_to_json`.

    :raises ValueError: when a field is missing or has the wrong shape.
    """
    if not isinstance(d, dict):
        raise ValueError(f"expected an object, got {type(d).__name__}")
    for key in ("variants", "reachable", "blocked_by", "neighbours", "first_allowed"):
        if key not in d:
            raise ValueError(f"field 'table.{key}': missing")
    k = d["variants"]
    if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= MAX_VARIANTS:
        raise ValueError(f"field 'table.variants': {k!r} is not an integer in [1, {MAX_VARIANTS}]")
    for key in ("reachable", "blocked_by", "neighbours", "first_allowed"):
        v = d[key]
        if not isinstance(v, list) or len(v) > MAX_ASSEMBLY_PARTS:
            raise ValueError(f"field 'table.{key}': expected a list of at most {MAX_ASSEMBLY_PARTS} entries")
    n = len(d["reachable"])
    full = (1 << n) - 1
    for key in ("reachable", "neighbours", "first_allowed"):
        if len(d[key]) != n or any(isinstance(m, bool) or not isinstance(m, int) or m < 0 for m in d[key]):
            raise ValueError(f"field 'table.{key}': expected {n} non-negative integers")
    if any(m >> k for m in d["reachable"]) or any(m & ~full for m in d["neighbours"]) \
            or any(m > 1 for m in d["first_allowed"]):
        raise ValueError("field 'table': a bitmask has bits beyond the parts or variants")
    rows = d["blocked_by"]
    if len(rows) != n or any(not isinstance(r, list) or len(r) != k for r in rows) or any(
            isinstance(m, bool) or not isinstance(m, int) or m < 0 or m & ~full for r in rows for m in r):
        raise ValueError(f"field 'table.blocked_by': expected {n} lists of {k} bitmasks over the parts")
    reach = (np.array(d["reachable"], dtype=np.int64)[:, None] >> np.arange(k)) & 1 != 0
    blocked = np.array(d["blocked_by"], dtype=np.int64).reshape(n, k) if n else np.zeros((0, k), np.int64)
    return ValidityTable(
        reachable=reach.reshape(n, k),
        blocked_by=blocked,
        neighbours=np.array(d["neighbours"], dtype=np.int64),
        first_allowed=np.array(d["first_allowed"], dtype=bool),
    )
