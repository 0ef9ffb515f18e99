"""The pure MDP core: validity table, valid actions, successor, and reasons. No MuJoCo here.

A state is a bitmask ``S`` of placed parts (bit ``i`` set = part ``i`` is in its target pose). The
validity of placing part ``a`` in state ``S`` decomposes exactly into per-(part, grasp variant) facts that
the simulator computes once per assembly (:func:`asp_gym.sim.build_validity_table`):

    valid(a, S) = not placed(a, S)
                  and supported(a, S)
                  and exists variant k: reachable[a, k] and (blocked_by[a, k] & S) == 0

* ``reachable[a, k]``: inverse kinematics reaches every checked pose of the descent of grasp variant k
  within joint limits and tolerance, and the arm does not hit the table.
* ``blocked_by[a, k]``: bitmask of parts that some robot geom (arm link, gripper, finger) or the held part
  touches somewhere along that descent. It is exact because each descent is fixed per (part, variant),
  independent of S, and contacts are pairwise.
* support rule: in the empty state only a profile can be placed (``first_allowed``); later, the part
  must touch (share a face with) an already placed part (``neighbours[a] & S != 0``).

This module is the single implementation of "is this placement valid" used by the env, the expert and
the planners.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

__all__ = [
    "FailureReason",
    "ValidityTable",
    "state_from_parts",
    "parts_from_state",
    "successor",
    "support_facts",
]


class FailureReason(enum.StrEnum):
    """Why an action is not valid (the values are the env's ``info["failure"]`` strings)."""

    ALREADY_PLACED = "already_placed"
    NOT_A_PART = "not_a_part"
    UNREACHABLE = "unreachable"
    UNSUPPORTED = "unsupported"
    BLOCKED = "blocked"
    DEAD_END = "dead_end"
    # The frames3d level only (asp_gym.core3d); the flat table never returns these.
    UNSTABLE = "unstable"
    OVER_HOLD_BUDGET = "over_hold_budget"
    HOLDER_BLOCKS = "holder_blocks"


def state_from_parts(placed: Iterable[int]) -> int:
    """Bitmask of a collection of placed part indices."""
    s = 0
    for i in placed:
        s |= 1 << int(i)
    return s


def parts_from_state(state: int) -> tuple[int, ...]:
    """Sorted part indices set in a bitmask."""
    out = []
    i = 0
    while state:
        if state & 1:
            out.append(i)
        state >>= 1
        i += 1
    return tuple(out)


def successor(state: int, action: int) -> int:
    """The state after placing part ``action`` (no validity check; see :meth:`ValidityTable.is_valid`)."""
    return state | (1 << int(action))


def support_facts(assembly) -> tuple[np.ndarray, np.ndarray]:
    """The geometric half of a :class:`ValidityTable`: ``(neighbours, first_allowed)`` of an assembly.

    ``neighbours[a]`` is the bitmask of the parts touching part ``a``; ``first_allowed[a]`` says whether
    part ``a`` may be placed in the empty state (profiles yes, angle brackets no).
    """
    from asp_gym.parts import PartType

    n = assembly.num_parts
    touching = assembly.touching
    neighbours = np.array([sum(1 << j for j in range(n) if touching[i, j]) for i in range(n)], dtype=np.int64)
    first = np.array([p.type != PartType.ANGLE_BRACKET for p in assembly.parts], dtype=bool)
    return neighbours, first


@dataclass(frozen=True, eq=False)
class ValidityTable:
    """Per-assembly placement facts, from which validity in every state follows.

    :param reachable: bool array (N, K): grasp variant k of part a reaches every descent pose.
        Padding variants (parts with fewer variants) are False.
    :param blocked_by: int64 array (N, K): bitmask of parts that collide with variant k's descent.
    :param neighbours: int64 array (N,): bitmask of parts touching part a (face contact).
    :param first_allowed: bool array (N,): part a may be placed first (profiles).
    :param variant_names: optional names of the K variant slots per part, for diagnostics.
    """

    reachable: np.ndarray
    blocked_by: np.ndarray
    neighbours: np.ndarray
    first_allowed: np.ndarray
    variant_names: tuple[tuple[str, ...], ...] | None = None

    level = "flat"

    def __post_init__(self) -> None:
        n, k = self.reachable.shape
        if self.blocked_by.shape != (n, k):
            raise ValueError(f"blocked_by has shape {self.blocked_by.shape}, expected {(n, k)}")
        if self.neighbours.shape != (n,) or self.first_allowed.shape != (n,):
            raise ValueError("neighbours and first_allowed must have shape (N,)")
        for name in ("reachable", "blocked_by", "neighbours", "first_allowed"):
            getattr(self, name).setflags(write=False)
        # Precomputed Python ints for the hot path (env step, expert search).
        indexed = tuple(tuple([(j, b) for j, (r, b) in enumerate(zip(ra, ba, strict=True)) if r])
                        for ra, ba in zip(self.reachable.tolist(), self.blocked_by.tolist(), strict=True))
        object.__setattr__(self, "_indexed_variants", indexed)
        object.__setattr__(self, "_variants", tuple(tuple([b for _, b in row]) for row in indexed))
        object.__setattr__(self, "_nbrs", tuple(self.neighbours.tolist()))
        object.__setattr__(self, "_first", tuple(self.first_allowed.tolist()))
        object.__setattr__(self, "_mask_cache", {})

    @property
    def num_parts(self) -> int:
        return int(self.reachable.shape[0])

    @property
    def full_state(self) -> int:
        return (1 << self.num_parts) - 1

    # ------------------------------------------------------------------ validity
    def is_valid(self, state: int, action: int) -> bool:
        """Whether placing part ``action`` in ``state`` is valid."""
        a = int(action)
        if a < 0 or a >= self.num_parts or (state >> a) & 1:
            return False
        if state == 0:
            if not self._first[a]:
                return False
        elif not (self._nbrs[a] & state):
            return False
        return any(not (b & state) for b in self._variants[a])

    def valid_actions(self, state: int) -> int:
        """Bitmask of the valid actions in ``state`` (memoised per state)."""
        cache = self._mask_cache
        m = cache.get(state)
        if m is None:
            m = 0
            for a in range(self.num_parts):
                if self.is_valid(state, a):
                    m |= 1 << a
            if len(cache) < 1 << 16:
                cache[state] = m
        return m

    def valid_action_list(self, state: int) -> tuple[int, ...]:
        return parts_from_state(self.valid_actions(state))

    def valid_action_masks(self, states: np.ndarray) -> np.ndarray:
        """Vectorised validity: bool array (len(states), N) for an int64 array of states."""
        s = np.asarray(states, dtype=np.int64)[:, None]
        n = self.num_parts
        bits = np.int64(1) << np.arange(n, dtype=np.int64)[None, :]
        unplaced = (s & bits) == 0
        supported = np.where(s == 0, self.first_allowed[None, :], (s & self.neighbours[None, :]) != 0)
        free = ((s[:, :, None] & self.blocked_by[None, :, :]) == 0) & self.reachable[None, :, :]
        return unplaced & supported & free.any(axis=2)

    def reason(self, state: int, action: int) -> tuple[FailureReason | None, tuple[int, ...]]:
        """Why ``action`` is invalid in ``state`` (``(None, ())`` when it is valid).

        The second item lists the placed parts that block every reachable grasp variant (for
        ``BLOCKED``), else is empty. Checks run in the order not-a-part, already-placed, unreachable,
        unsupported, blocked.
        """
        a = int(action)
        if a < 0 or a >= self.num_parts:
            return FailureReason.NOT_A_PART, ()
        if (state >> a) & 1:
            return FailureReason.ALREADY_PLACED, ()
        if not self._variants[a]:
            return FailureReason.UNREACHABLE, ()
        if (state == 0 and not self._first[a]) or (state != 0 and not (self._nbrs[a] & state)):
            return FailureReason.UNSUPPORTED, ()
        if all(b & state for b in self._variants[a]):
            blockers = 0
            for b in self._variants[a]:
                blockers |= b & state
            return FailureReason.BLOCKED, parts_from_state(blockers)
        return None, ()

    def free_variants(self, state: int, action: int) -> tuple[int, ...]:
        """Indices of the grasp variants of ``action`` that are reachable and unblocked in ``state``."""
        return tuple(k for k, b in self._indexed_variants[int(action)] if not (b & state))

    def is_dead_end(self, state: int) -> bool:
        """True when parts remain unplaced but no action is valid."""
        return state != self.full_state and self.valid_actions(state) == 0

    def is_valid_sequence(self, sequence) -> bool:
        """True when placing ``sequence`` in order from the empty state is valid at every step and places
        every part (what a replay through the env would report as success)."""
        s = 0
        for a in sequence:
            a = int(a)
            if not 0 <= a < self.num_parts or not self.is_valid(s, a):
                return False
            s |= 1 << a
        return s == self.full_state

    def first_valid_order(self, target: int | None = None) -> tuple[int, ...] | None:
        """The lexicographically smallest valid order that places exactly the parts of ``target``, or None
        when no valid order does.

        Depth-first search over the subsets of ``target`` (lowest part index first; dead states are
        remembered, so each state is expanded at most once).

        :param target: bitmask of the parts to place (None: every part, i.e. a complete order).
        """
        goal = self.full_state if target is None else int(target)
        dead: set[int] = set()

        def search(state: int) -> list[int] | None:
            if state == goal:
                return []
            if state in dead:
                return None
            for a in parts_from_state(self.valid_actions(state) & goal):
                rest = search(state | (1 << a))
                if rest is not None:
                    return [a, *rest]
            dead.add(state)
            return None

        order = search(0)
        return None if order is None else tuple(order)

    # ------------------------------------------------------------------ serialisation
    def to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "reachable": np.asarray(self.reachable),
            "blocked_by": np.asarray(self.blocked_by),
            "neighbours": np.asarray(self.neighbours),
            "first_allowed": np.asarray(self.first_allowed),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> ValidityTable:
        return cls(
            reachable=np.asarray(arrays["reachable"], dtype=bool).copy(),
            blocked_by=np.asarray(arrays["blocked_by"], dtype=np.int64).copy(),
            neighbours=np.asarray(arrays["neighbours"], dtype=np.int64).copy(),
            first_allowed=np.asarray(arrays["first_allowed"], dtype=bool).copy(),
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ValidityTable):
            return NotImplemented
        return all(np.array_equal(getattr(self, f), getattr(other, f)) for f in
                   ("reachable", "blocked_by", "neighbours", "first_allowed"))

    def __hash__(self) -> int:
        return hash((self.reachable.tobytes(), self.blocked_by.tobytes(), self.neighbours.tobytes()))

    def __getstate__(self):
        return {"arrays": self.to_arrays(), "variant_names": self.variant_names}

    def __setstate__(self, st):
        arrays = st["arrays"]
        for k, v in arrays.items():
            object.__setattr__(self, k, np.array(v))
        object.__setattr__(self, "variant_names", st["variant_names"])
        self.__post_init__()
