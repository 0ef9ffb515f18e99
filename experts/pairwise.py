"""How far a level's validity is from pairwise: the *pairwise gap* of a validity table.

A pairwise model of placement validity knows only what it can observe on states of at most two parts: for
every part ``a``, whether it is valid in the empty state, and for every other part ``b``, what happens when
``a`` is placed with only ``b`` in place: which of ``a``'s grasp variants stay free
(``free({b}, a)``), whether ``a`` is supported by ``b``, and whether some other rule refuses it. It composes
those facts the way the flat level's rule composes them (:mod:`asp_gym.core`):

    pairwise(a, S) = a not in S
                     and (valid(a, {}) if S is empty else
                          [some b in S supports a]
                          and [the free variants of a in every {b}, b in S, share one]
                          and [no b in S refuses a for another reason])

On the flat level this is the rule itself, so the composition is exact and the gap is 0 by construction.
On a level whose validity depends on the whole placed set (the 3D level's stability, holding budget and
holders, :mod:`asp_gym.core3d`), the composition is wrong on some states. The gap of a table is the share of
*reachable* (state, action) pairs, over every state reachable from the empty state by valid placements and
every part not yet placed in it, whose validity differs from the composition's.

Works on any table with the methods of :class:`asp_gym.core.ValidityTable` (``is_valid``, ``reason``,
``free_variants``, ``valid_actions``, ``num_parts``).
"""

from __future__ import annotations

from dataclasses import dataclass

from asp_gym.core import FailureReason, parts_from_state

__all__ = ["PairwiseFacts", "pairwise_facts", "pairwise_gap", "PairwiseGap", "reachable_states"]

_PAIRWISE_REASONS = (None, FailureReason.UNSUPPORTED, FailureReason.BLOCKED)
"""Reasons on a one-part state that the composition accounts for itself (support is an OR over the placed
parts, blocking an intersection of free variants); any other reason refuses the pair."""


@dataclass(frozen=True)
class PairwiseFacts:
    """What a pairwise model observes on states of at most two parts.

    :param valid_first: (N,) whether each part is valid in the empty state.
    :param free: ``free[a][b]``: bitmask of the grasp variants of ``a`` free when only ``b`` is placed.
    :param supports: ``supports[a]``: bitmask of the parts ``b`` that support ``a`` on their own.
    :param refuses: ``refuses[a]``: bitmask of the parts ``b`` with which ``a`` is refused for a reason other
        than support or blocking.
    """

    valid_first: tuple[bool, ...]
    free: tuple[tuple[int, ...], ...]
    supports: tuple[int, ...]
    refuses: tuple[int, ...]

    def composed(self, state: int, a: int) -> bool:
        """The pairwise composition's validity of placing ``a`` in ``state``."""
        if (state >> a) & 1:
            return False
        if state == 0:
            return self.valid_first[a]
        if not (self.supports[a] & state) or (self.refuses[a] & state):
            return False
        common = -1
        for b in parts_from_state(state):
            common &= self.free[a][b]
            if not common:
                return False
        return True


def _variant_bits(variants) -> int:
    bits = 0
    for k in variants:
        bits |= 1 << int(k)
    return bits


def pairwise_facts(table) -> PairwiseFacts:
    """The facts of ``table`` on states of at most two parts (see the module docstring)."""
    n = table.num_parts
    valid_first = tuple(bool(table.is_valid(0, a)) for a in range(n))
    free, supports, refuses = [], [], []
    for a in range(n):
        row, sup, ref = [0] * n, 0, 0
        for b in range(n):
            if b == a:
                continue
            s = 1 << b
            row[b] = _variant_bits(table.free_variants(s, a))
            reason, _ = table.reason(s, a)
            if reason != FailureReason.UNSUPPORTED:
                sup |= s
            if reason not in _PAIRWISE_REASONS:
                ref |= s
        free.append(tuple(row))
        supports.append(sup)
        refuses.append(ref)
    return PairwiseFacts(valid_first, tuple(free), tuple(supports), tuple(refuses))


def reachable_states(table) -> list[int]:
    """Every state reachable from the empty state by valid placements, in breadth-first order."""
    seen, frontier = {0}, [0]
    order = [0]
    while frontier:
        nxt = []
        for s in frontier:
            for a in parts_from_state(table.valid_actions(s)):
                t = s | (1 << a)
                if t not in seen:
                    seen.add(t)
                    nxt.append(t)
        order.extend(nxt)
        frontier = nxt
    return order


@dataclass(frozen=True)
class PairwiseGap:
    """The pairwise gap of one table.

    :param pairs: reachable (state, unplaced part) pairs.
    :param differ: pairs where the composition is wrong.
    :param false_valid: of those, pairs the composition calls valid that are not (the usual error: it cannot
        see the placed set as a whole).
    """

    pairs: int
    differ: int
    false_valid: int

    @property
    def gap(self) -> float:
        return self.differ / self.pairs if self.pairs else 0.0


def pairwise_gap(table) -> PairwiseGap:
    """The pairwise gap of ``table`` over its reachable states (see the module docstring)."""
    facts = pairwise_facts(table)
    n, full = table.num_parts, (1 << table.num_parts) - 1
    pairs = differ = false_valid = 0
    for s in reachable_states(table):
        if s == full:
            continue
        valid = table.valid_actions(s)
        for a in range(n):
            if (s >> a) & 1:
                continue
            pairs += 1
            truth, composed = bool((valid >> a) & 1), facts.composed(s, a)
            if truth != composed:
                differ += 1
                false_valid += composed
    return PairwiseGap(pairs, differ, false_valid)
