"""The pure MDP core of the ``frames3d`` level: validity in a state, with gravity and a hold budget.

A state is a bitmask ``S`` of placed parts, as on the flat level (:mod:`asp_gym.core`). The per-(part,
grasp variant) facts come from the simulator once per assembly; the set-dependent part (which placed
clusters stand, which are held, where the holders are) is the analytic rule of :mod:`asp_gym.stability`:

    valid(a, S) = a not in S
                  and (grounded[a] or neighbours[a] & S)
                  and exists k: reachable[a, k] and (blocked_by[a, k] & S) == 0
                                and (holder_blocked[a, k] & holder_parts(S)) == 0
                  and num_held(S | a) <= hold_budget
                  and (S | a != full or num_held(S | a) == 0)        # the finished frame stands by itself

* ``reachable[a, k]``: the whole motion of variant k (transit, approach, release, retreat) is within the
  arm's reach and misses the table and the arm itself.
* ``blocked_by[a, k]``: bitmask of the parts the motion touches.
* ``holder_blocked[a, k]``: bit ``h`` set when the holder gripping part ``h`` intersects the motion.
* ``grounded[a]``: the part touches the table and is not a bracket; any other part needs a placed neighbour.
* ``holder_parts(S)``, ``num_held(S)``: the stability rule (:mod:`asp_gym.stability`).

This module is the single implementation of "is this placement valid" on this level, used by the env, the
expert and the planners.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from asp_gym.core import FailureReason, ValidityTable, parts_from_state
from asp_gym.stability import StabilityFacts

__all__ = ["FramesValidityTable"]

_ARRAY_FIELDS = ("reachable", "blocked_by", "holder_blocked", "neighbours", "grounded")
_STABILITY_PREFIX = "stability_"


@dataclass(frozen=True, eq=False)
class FramesValidityTable:
    """Per-assembly placement facts of a ``frames3d`` assembly, from which validity in every state follows.

    :param reachable: bool array (N, K): variant k of part a has a collision-free full motion except for
        parts and holders. Padding variants are False.
    :param blocked_by: int64 array (N, K): bitmask of the parts variant k's motion touches.
    :param holder_blocked: int64 array (N, K): bit h set when the holder gripping part h intersects the motion.
    :param neighbours: int64 array (N,): bitmask of the parts touching part a.
    :param grounded: bool array (N,): part a touches the table and is not a bracket.
    :param stability: the facts of the stability rule (:func:`asp_gym.stability.stability_facts`).
    :param hold_budget: how many clusters may be held at a time (0: every placed cluster must stand).
    :param variant_names: optional names of the K variant slots per part, for diagnostics.
    """

    reachable: np.ndarray
    blocked_by: np.ndarray
    holder_blocked: np.ndarray
    neighbours: np.ndarray
    grounded: np.ndarray
    stability: StabilityFacts
    hold_budget: int = 1
    variant_names: tuple[tuple[str, ...], ...] | None = field(default=None)

    level = "frames3d"

    def __post_init__(self) -> None:
        n, k = self.reachable.shape
        for name in ("blocked_by", "holder_blocked"):
            if getattr(self, name).shape != (n, k):
                raise ValueError(f"{name} has shape {getattr(self, name).shape}, expected {(n, k)}")
        if self.neighbours.shape != (n,) or self.grounded.shape != (n,):
            raise ValueError("neighbours and grounded must have shape (N,)")
        if self.stability.num_parts != n:
            raise ValueError(f"stability has {self.stability.num_parts} parts, the table {n}")
        if isinstance(self.hold_budget, bool) or not isinstance(self.hold_budget, (int, np.integer)) \
                or self.hold_budget < 0:
            raise ValueError(f"hold_budget={self.hold_budget!r} must be an int >= 0")
        object.__setattr__(self, "hold_budget", int(self.hold_budget))
        for name in _ARRAY_FIELDS:
            getattr(self, name).setflags(write=False)
        # Python ints for the hot path: per part, the (slot, blockers, holder blockers) of reachable variants.
        rows = zip(self.reachable.tolist(), self.blocked_by.tolist(), self.holder_blocked.tolist(), strict=True)
        indexed = tuple(tuple((j, b, h) for j, (r, b, h) in enumerate(zip(ra, ba, ha, strict=True)) if r)
                        for ra, ba, ha in rows)
        object.__setattr__(self, "_indexed_variants", indexed)
        object.__setattr__(self, "_variants", tuple(tuple((b, h) for _, b, h in row) for row in indexed))
        object.__setattr__(self, "_nbrs", tuple(self.neighbours.tolist()))
        object.__setattr__(self, "_grounded", tuple(self.grounded.tolist()))
        object.__setattr__(self, "_mask_cache", {})
        object.__setattr__(self, "_n", int(n))  # read on every step and mask: kept, not recomputed
        object.__setattr__(self, "_full", (1 << int(n)) - 1)

    @property
    def num_parts(self) -> int:
        return self._n

    @property
    def full_state(self) -> int:
        return self._full

    def with_hold_budget(self, hold_budget: int) -> FramesValidityTable:
        """The same facts with another hold budget."""
        return FramesValidityTable(
            np.array(self.reachable), np.array(self.blocked_by), np.array(self.holder_blocked),
            np.array(self.neighbours), np.array(self.grounded), self.stability, hold_budget, self.variant_names)

    # ------------------------------------------------------------------ validity
    def _supported(self, state: int, a: int) -> bool:
        return self._grounded[a] or bool(self._nbrs[a] & state)

    def _stands(self, state: int, a: int) -> bool:
        """The hold terms: the budget after placing ``a``, and nothing held once the frame is complete."""
        after = state | (1 << a)
        held = self.stability.num_held(after)
        return held <= self.hold_budget and (after != self.full_state or held == 0)

    def is_valid(self, state: int, action: int) -> bool:
        """Whether placing part ``action`` in ``state`` is valid."""
        a = int(action)
        if a < 0 or a >= self.num_parts or (state >> a) & 1 or not self._supported(state, a):
            return False
        holders = self.stability.holder_parts(state) if state else 0
        if not any(not (b & state) and not (h & holders) for b, h in self._variants[a]):
            return False
        return self._stands(state, a)

    def valid_actions(self, state: int) -> int:
        """Bitmask of the valid actions in ``state`` (memoised per state)."""
        cache = self._mask_cache
        m = cache.get(state)
        if m is None:
            m = 0
            holders = self.stability.holder_parts(state) if state else 0
            num_held, budget, full = self.stability.num_held, self.hold_budget, self.full_state
            for a, variants in enumerate(self._variants):  # is_valid, with the per-state terms hoisted
                bit = 1 << a
                if state & bit or not (self._grounded[a] or self._nbrs[a] & state):
                    continue
                if any(not (b & state) and not (h & holders) for b, h in variants):
                    held = num_held(state | bit)
                    if held <= budget and (state | bit != full or held == 0):
                        m |= bit
            if len(cache) < 1 << 16:
                cache[state] = m
        return m

    def valid_action_masks(self, states: np.ndarray) -> np.ndarray:
        """Vectorised validity: bool array (len(states), N) for an int64 array of states.

        The pairwise terms are numpy over all states at once; the stability terms loop per state.
        """
        s = np.asarray(states, dtype=np.int64).reshape(-1)
        n = self.num_parts
        bits = np.int64(1) << np.arange(n, dtype=np.int64)
        holders = np.array([self.stability.holder_parts(int(x)) for x in s.tolist()], dtype=np.int64)
        unplaced = (s[:, None] & bits[None, :]) == 0
        supported = self.grounded[None, :] | ((s[:, None] & self.neighbours[None, :]) != 0)
        free = (((s[:, None, None] & self.blocked_by[None]) == 0)
                & ((holders[:, None, None] & self.holder_blocked[None]) == 0) & self.reachable[None])
        mask = unplaced & supported & free.any(axis=2)
        for row, col in zip(*np.nonzero(mask), strict=True):
            mask[row, col] = self._stands(int(s[row]), int(col))
        return mask

    def reason(self, state: int, action: int) -> tuple[FailureReason | None, tuple[int, ...]]:
        """Why ``action`` is invalid in ``state`` (``(None, ())`` when it is valid), with the culprit parts.

        Checks run in the order not-a-part, already-placed, unreachable, unsupported, blocked (culprits:
        the placed parts blocking the reachable variants), holder-blocks (culprits: the gripped parts whose
        holders block every variant left free by the placed parts), then over-hold-budget (hold budget > 0)
        or unstable (hold budget 0, or the last placement leaves a cluster held), whose culprits are the
        parts of the held clusters after the placement.
        """
        a = int(action)
        if a < 0 or a >= self.num_parts:
            return FailureReason.NOT_A_PART, ()
        if (state >> a) & 1:
            return FailureReason.ALREADY_PLACED, ()
        if not self._variants[a]:
            return FailureReason.UNREACHABLE, ()
        if not self._supported(state, a):
            return FailureReason.UNSUPPORTED, ()
        unblocked = [h for b, h in self._variants[a] if not (b & state)]
        if not unblocked:
            blockers = 0
            for b, _ in self._variants[a]:
                blockers |= b & state
            return FailureReason.BLOCKED, parts_from_state(blockers)
        holders = self.stability.holder_parts(state) if state else 0
        if all(h & holders for h in unblocked):
            culprits = 0
            for h in unblocked:
                culprits |= h & holders
            return FailureReason.HOLDER_BLOCKS, parts_from_state(culprits)
        after = state | (1 << a)
        hold = self.stability.hold_state(after)
        if hold.num_held > self.hold_budget:
            why = FailureReason.OVER_HOLD_BUDGET if self.hold_budget > 0 else FailureReason.UNSTABLE
            return why, parts_from_state(hold.held_parts)
        if after == self.full_state and hold.num_held:
            return FailureReason.UNSTABLE, parts_from_state(hold.held_parts)
        return None, ()

    def free_variants(self, state: int, action: int) -> tuple[int, ...]:
        """Indices of the variants of ``action`` that are reachable, unblocked and clear of the holders."""
        holders = self.stability.holder_parts(state) if state else 0
        return tuple(k for k, b, h in self._indexed_variants[int(action)] if not (b & state) and not (h & holders))

    # The searches only read num_parts, full_state, is_valid and valid_actions: one implementation for both levels.
    valid_action_list = ValidityTable.valid_action_list
    is_dead_end = ValidityTable.is_dead_end
    is_valid_sequence = ValidityTable.is_valid_sequence
    first_valid_order = ValidityTable.first_valid_order

    # ------------------------------------------------------------------ serialisation
    def to_arrays(self) -> dict[str, np.ndarray]:
        """A flat dict of numpy arrays: the table's arrays, ``hold_budget`` (0-d) and the stability facts
        (keys prefixed ``stability_``)."""
        out = {name: np.asarray(getattr(self, name)) for name in _ARRAY_FIELDS}
        out["hold_budget"] = np.asarray(self.hold_budget, dtype=np.int64)
        out.update({_STABILITY_PREFIX + k: v for k, v in self.stability.to_arrays().items()})
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> FramesValidityTable:
        """Inverse of :meth:`to_arrays`."""
        facts = StabilityFacts.from_arrays({k[len(_STABILITY_PREFIX):]: v for k, v in arrays.items()
                                            if k.startswith(_STABILITY_PREFIX)})
        return cls(
            reachable=np.asarray(arrays["reachable"], dtype=bool).copy(),
            blocked_by=np.asarray(arrays["blocked_by"], dtype=np.int64).copy(),
            holder_blocked=np.asarray(arrays["holder_blocked"], dtype=np.int64).copy(),
            neighbours=np.asarray(arrays["neighbours"], dtype=np.int64).copy(),
            grounded=np.asarray(arrays["grounded"], dtype=bool).copy(),
            stability=facts,
            hold_budget=int(arrays["hold_budget"]),
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FramesValidityTable):
            return NotImplemented
        return (self.hold_budget == other.hold_budget and self.stability == other.stability
                and all(np.array_equal(getattr(self, f), getattr(other, f)) for f in _ARRAY_FIELDS))

    def __hash__(self) -> int:
        return hash((self.reachable.tobytes(), self.blocked_by.tobytes(), self.holder_blocked.tobytes(),
                     self.neighbours.tobytes(), self.hold_budget, self.stability))

    def __getstate__(self):
        return {"arrays": self.to_arrays(), "variant_names": self.variant_names}

    def __setstate__(self, st):
        fresh = FramesValidityTable.from_arrays(st["arrays"])
        for name in (*_ARRAY_FIELDS, "stability", "hold_budget"):
            object.__setattr__(self, name, getattr(fresh, name))
        object.__setattr__(self, "variant_names", st["variant_names"])
        self.__post_init__()
