"""The compact JSON form of a validity table, as a dataset record stores it (field ``table``; see
:mod:`experts.dataset_format`): a flat :class:`~asp_gym.core.ValidityTable` (no ``level`` key, as always) or a
:class:`~asp_gym.core3d.FramesValidityTable` (``"level": "frames3d"``, its stability facts and hold budget; the
codec of those in :mod:`experts.frames_codec`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from asp_gym.core import ValidityTable
from experts.table_fields import bitmask_rows

__all__ = ["table_to_json", "table_from_json"]


def table_to_json(table: Any) -> dict[str, Any]:
    """The compact JSON form of a validity table of either level (see the module docstring)."""
    if getattr(table, "level", "flat") == "frames3d":
        from experts.frames_codec import frames_table_to_json

        return frames_table_to_json(table)
    n, k = table.reachable.shape
    return {
        "variants": int(k),
        "reachable": [sum(1 << j for j in range(k) if table.reachable[a, j]) for a in range(n)],
        "blocked_by": [[int(b) for b in row] for row in table.blocked_by],
        "neighbours": [int(x) for x in table.neighbours],
        "first_allowed": [int(bool(x)) for x in table.first_allowed],
    }


def table_from_json(d: dict[str, Any]) -> Any:
    """Inverse of :func:`table_to_json`: a :class:`ValidityTable`, or a
    :class:`~asp_gym.core3d.FramesValidityTable` when ``d["level"] == "frames3d"``.

    :raises ValueError: when a field is missing or has the wrong shape.
    """
    if not isinstance(d, dict):
        raise ValueError(f"expected an object, got {type(d).__name__}")
    if "level" in d:
        if d["level"] != "frames3d":
            raise ValueError(f"field 'table.level': {d['level']!r} is not 'frames3d' (a flat table has no level)")
        from experts.frames_codec import frames_table_from_json

        return frames_table_from_json(d)
    n, k, reach, blocked = bitmask_rows(d, ("neighbours", "first_allowed"), flags=("first_allowed",))
    return ValidityTable(
        reachable=reach,
        blocked_by=blocked,
        neighbours=np.array(d["neighbours"], dtype=np.int64),
        first_allowed=np.array(d["first_allowed"], dtype=bool),
    )
