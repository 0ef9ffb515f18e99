"""The checked reading of the bitmask fields that both levels' validity tables store in a record's JSON (the
codecs :mod:`experts.table_codec` and :mod:`experts.frames_codec` share it)."""

from __future__ import annotations

from typing import Any

import numpy as np

from asp_gym.assembly import MAX_ASSEMBLY_PARTS
from experts.dataset_format import MAX_VARIANTS

__all__ = ["bitmask_rows", "mask_matrix"]


def bitmask_rows(d: dict[str, Any], per_part: tuple[str, ...], flags: tuple[str, ...] = ()
                 ) -> tuple[int, int, np.ndarray, np.ndarray]:
    """Check the fields both levels share (``variants``, ``reachable``, ``blocked_by``, ``neighbours``) and the
    level's other per-part integer lists ``per_part`` (of which ``flags`` hold 0/1); returns N, K, reachable
    (N, K) bool and blocked_by (N, K) int64.

    :raises ValueError: naming the first field that is missing or malformed.
    """
    for key in ("variants", "reachable", "blocked_by", *per_part):
        if key not in d:
            raise ValueError(f"field 'table.{key}': missing")
    k = d["variants"]
    if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= MAX_VARIANTS:
        raise ValueError(f"field 'table.variants': {k!r} is not an integer in [1, {MAX_VARIANTS}]")
    for key in ("reachable", "blocked_by", *per_part):
        v = d[key]
        if not isinstance(v, list) or len(v) > MAX_ASSEMBLY_PARTS:
            raise ValueError(f"field 'table.{key}': expected a list of at most {MAX_ASSEMBLY_PARTS} entries")
    n = len(d["reachable"])
    full = (1 << n) - 1
    for key in ("reachable", *per_part):
        if len(d[key]) != n or any(isinstance(m, bool) or not isinstance(m, int) or m < 0 for m in d[key]):
            raise ValueError(f"field 'table.{key}': expected {n} non-negative integers")
    if any(m >> k for m in d["reachable"]) or any(m & ~full for m in d["neighbours"]) \
            or any(m > 1 for key in flags for m in d[key]):
        raise ValueError("field 'table': a bitmask has bits beyond the parts or variants")
    blocked = mask_matrix(d, "blocked_by", n, k)
    reach = (np.array(d["reachable"], dtype=np.int64)[:, None] >> np.arange(k)) & 1 != 0
    return n, k, reach.reshape(n, k), blocked


def mask_matrix(d: dict[str, Any], key: str, n: int, k: int) -> np.ndarray:
    """Field ``key`` of ``d``: ``n`` lists of ``k`` bitmasks over the ``n`` parts, as an (n, k) int64 array.

    :raises ValueError: when it has another shape or a mask has bits beyond the parts.
    """
    full = (1 << n) - 1
    rows = d.get(key)
    if not isinstance(rows, list) or len(rows) != n or any(not isinstance(r, list) or len(r) != k for r in rows) or any(
            isinstance(m, bool) or not isinstance(m, int) or m < 0 or m & ~full for r in rows for m in r):
        raise ValueError(f"field 'table.{key}': expected {n} lists of {k} bitmasks over the parts")
    return np.array(rows, dtype=np.int64).reshape(n, k) if n else np.zeros((0, k), np.int64)
