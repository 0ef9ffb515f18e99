"""Reference answers by brute force: every one of the N! placement orders of an assembly replayed through
the pure core (:meth:`asp_gym.core.ValidityTable.is_valid`, or on the 3D level
:meth:`asp_gym.core3d.FramesValidityTable.is_valid`), one placement at a time. Exponential in N:
for tests, and for the benchmarks that measure the exact search (:mod:`experts.search`) against it."""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

from asp_gym.core import ValidityTable

if TYPE_CHECKING:  # pragma: no cover
    from asp_gym.core3d import FramesValidityTable

__all__ = ["brute_force_replay", "brute_force_sequences"]


def brute_force_replay(table: ValidityTable | FramesValidityTable) -> tuple[set[tuple[int, ...]], int]:
    """Reference: replay all N! permutations one placement at a time through
    :meth:`ValidityTable.is_valid`, each replay stopping at its first invalid placement. For tests and
    benchmarks; exponential in N.

    :returns: the complete orders, and the most parts any order places before its first invalid
        placement (N when some order is complete).
    """
    out, longest = set(), 0
    for order in itertools.permutations(range(table.num_parts)):
        state = 0
        for a in order:
            if not table.is_valid(state, a):
                break
            state |= 1 << a
        else:
            out.add(order)
        longest = max(longest, state.bit_count())
    return out, longest


def brute_force_sequences(table: ValidityTable | FramesValidityTable) -> set[tuple[int, ...]]:
    """Reference: the complete orders found by replaying all N! permutations (:func:`brute_force_replay`).
    For tests and for the speed-up benchmark; exponential in N."""
    return brute_force_replay(table)[0]
