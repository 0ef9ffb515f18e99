"""Exact search over an assembly's placement states: feasibility, expert actions, sequence counts.

The search runs on the pure MDP core (:class:`asp_gym.core.ValidityTable`, or on the 3D level
:class:`asp_gym.core3d.FramesValidityTable`: it reads only ``num_parts``, ``valid_actions`` and
``valid_action_masks``, which both tables have) and never re-implements validity. A state is a bitmask of placed parts; validity of a placement depends only on the state, not
on the order that produced it, so the search is memoised over *subsets*, not over orders:

1. Forward, layer by layer (layer ``k`` = states with ``k`` parts placed), every state reachable from
   the empty state by valid placements, using the table's vectorised
   :meth:`~asp_gym.core.ValidityTable.valid_action_masks` on each layer (above 8 parts; below, numpy's
   per-call overhead dominates and the same layered search runs on Python ints over
   :meth:`~asp_gym.core.ValidityTable.valid_actions`).
2. Backward, from the full state, the number of complete continuations of every reachable state::

       count(full) = 1,     count(S) = sum over valid a in S of count(S | {a})

   and, the same way, the number of continuations that end in a *failure state* (incomplete, no valid
   action).

The expert actions of a state are the valid actions whose successor still has a complete continuation
(``count > 0``): the multi-label imitation targets of the thesis (Sec. 5.1.1, "placement action
trajectory"). The assembly is feasible iff ``count(empty) > 0``. Counting costs one pass over the
reachable states, never an enumeration of orders: a typical 15-part assembly takes a few ms, and even
one where all 15! ~ 1.3e12 orders are feasible (2^15 reachable states) takes well under a second; :meth:`Solution.sequences` enumerates lazily and
:meth:`Solution.sample_sequences` draws exactly uniform complete orders by unranking a uniform integer
against the counts.

Counts are exact Python ints (int64 arithmetic up to 20 parts, where ``20! < 2**63``; Python-object
arithmetic above).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator
from typing import TYPE_CHECKING

import numpy as np

from asp_gym.core import ValidityTable, parts_from_state

if TYPE_CHECKING:  # pragma: no cover
    from asp_gym.assembly import Assembly
    from asp_gym.assembly3d import Assembly3D
    from asp_gym.core3d import FramesValidityTable

__all__ = ["Solution", "solve", "solve_table"]

_INT64_MAX_PARTS = 20
"""Largest part count whose order counts fit int64 (20! < 2**63 - 1 < 21!)."""
_PYTHON_MAX_PARTS = 8
"""Up to this many parts the search runs on Python ints (numpy's per-call overhead dominates there)."""


class Solution:
    """The exact solution of one assembly: every reachable state with its valid actions and counts.

    Build it with :func:`solve` (from an assembly, via MuJoCo) or :func:`solve_table` (from a validity
    table, pure). States are int bitmasks of placed parts; methods that take ``placed`` also accept an
    iterable of part indices.

    :ivar table: the :class:`~asp_gym.core.ValidityTable` (or frames3d
        :class:`~asp_gym.core3d.FramesValidityTable`) solved.
    :ivar num_parts: number of parts N.
    :ivar feasible: whether some order places every part.
    :ivar num_sequences: number of complete placement orders (exact Python int).
    :ivar num_failure_sequences: number of orders that stop in a failure state (incomplete, nothing
        placeable), the thesis's incomplete "inter solutions".
    :ivar num_reachable_states: number of states reachable from the empty state (including it).
    """

    def __init__(self, table: ValidityTable) -> None:
        self.table = table
        self.num_parts = n = table.num_parts
        if n < 1:
            raise ValueError("solve_table: the validity table has no parts")
        full = (1 << n) - 1
        search = _search_python if n <= _PYTHON_MAX_PARTS else _search_numpy
        layers, counts, fcounts, valid_masks, expert_masks = search(table)
        self._layers = layers
        self._counts = counts
        self._fcounts = fcounts
        self._valid = valid_masks
        self._expert = expert_masks
        self._full = full
        self._extra: dict[int, tuple[int, int]] = {}  # states not reachable from empty: (count, expert)
        self.num_sequences: int = int(counts[0][0])
        self.num_failure_sequences: int = int(fcounts[0][0])
        self.feasible: bool = self.num_sequences > 0
        self.num_reachable_states: int = int(sum(layer.size for layer in layers))

    # ------------------------------------------------------------------ state lookup
    def _state(self, placed: int | Iterable[int]) -> int:
        if isinstance(placed, (int, np.integer)):
            s = int(placed)
            if s < 0 or s > self._full:
                raise ValueError(f"state {s:#x} has bits outside the {self.num_parts} parts")
            return s
        s = 0
        for i in placed:
            i = int(i)
            if not 0 <= i < self.num_parts:
                raise ValueError(f"placed part {i} is not a part index (0..{self.num_parts - 1})")
            s |= 1 << i
        return s

    def _index(self, state: int) -> tuple[int, int]:
        """(layer, position) of a reachable state, or (layer, -1)."""
        k = state.bit_count()
        layer = self._layers[k]
        j = int(np.searchsorted(layer, state))
        if j < layer.size and int(layer[j]) == state:
            return k, j
        return k, -1

    def is_reachable(self, placed: int | Iterable[int]) -> bool:
        """Whether the state can be reached from the empty state by valid placements."""
        return self._index(self._state(placed))[1] >= 0

    def _count_expert(self, state: int) -> tuple[int, int]:
        """(count, expert mask) of any state, reachable from empty or not (memoised)."""
        k, j = self._index(state)
        if j >= 0:
            return int(self._counts[k][j]), int(self._expert[k][j])
        hit = self._extra.get(state)
        if hit is not None:
            return hit
        if state == self._full:
            out = (1, 0)
        else:
            total, expert = 0, 0
            for a in parts_from_state(self.table.valid_actions(state)):
                c = self._count_expert(state | (1 << a))[0]
                if c:
                    total += c
                    expert |= 1 << a
            out = (total, expert)
        self._extra[state] = out
        return out

    # ------------------------------------------------------------------ labels
    def count(self, placed: int | Iterable[int] = 0) -> int:
        """Number of complete continuations (orders of the remaining parts) from a state."""
        return self._count_expert(self._state(placed))[0]

    def expert_action_mask(self, placed: int | Iterable[int]) -> int:
        """Bitmask of the expert actions in a state: valid placements after which completion is still
        possible (0 in the full state, in failure states and in states that can no longer complete)."""
        return self._count_expert(self._state(placed))[1]

    def expert_actions(self, placed: int | Iterable[int]) -> frozenset[int]:
        """The expert actions (part indices) in a state; see :meth:`expert_action_mask`."""
        return frozenset(parts_from_state(self.expert_action_mask(placed)))

    def valid_action_mask(self, placed: int | Iterable[int]) -> int:
        """Bitmask of the valid actions in a state (from the table)."""
        s = self._state(placed)
        k, j = self._index(s)
        return int(self._valid[k][j]) if j >= 0 else self.table.valid_actions(s)

    def expert_states(self) -> list[int]:
        """Every state that lies on some complete sequence, excluding the full state, by increasing
        number of placed parts (then by bitmask). Empty for an infeasible assembly. These are the
        imitation-learning samples: pair each with :meth:`expert_action_mask`."""
        out: list[int] = []
        for k in range(self.num_parts):
            layer, c = self._layers[k], self._counts[k]
            if layer.size:
                out.extend(int(s) for s in layer[c > 0])
        return out

    def failure_states(self) -> list[int]:
        """Reachable incomplete states in which no part can be placed, by increasing number of placed
        parts (then by bitmask)."""
        out: list[int] = []
        for k in range(self.num_parts):
            layer, v = self._layers[k], self._valid[k]
            if layer.size:
                out.extend(int(s) for s in layer[v == 0])
        return out

    def reachable_states(self) -> list[int]:
        """Every state reachable from the empty state (including it), by layer then bitmask."""
        return [int(s) for layer in self._layers for s in layer]

    def state_counts(self) -> dict[int, int]:
        """``{state: count(state)}`` for every reachable state."""
        return {
            int(s): int(c)
            for layer, cs in zip(self._layers, self._counts, strict=True)
            for s, c in zip(layer, cs, strict=True)
        }

    # ------------------------------------------------------------------ sequences
    def sequences(self, limit: int | None = None) -> Iterator[tuple[int, ...]]:
        """Complete placement orders (tuples of part indices), lazily, in lexicographic order.

        :param limit: stop after this many (None: all ``num_sequences``; beware that this can be
            astronomically many beyond ~12 parts).
        """
        if limit is not None and limit < 0:
            raise ValueError(f"limit={limit} must be >= 0")
        yield from itertools.islice(self._walk(self.expert_action_mask, complete=True), limit)

    def failure_sequences(self, limit: int | None = None) -> Iterator[tuple[int, ...]]:
        """Incomplete orders that end in a failure state (nothing more can be placed), lazily, in
        lexicographic order; ``num_failure_sequences`` of them.

        :param limit: stop after this many (None: all).
        """
        if limit is not None and limit < 0:
            raise ValueError(f"limit={limit} must be >= 0")
        yield from itertools.islice(self._walk(self.valid_action_mask, complete=False), limit)

    def _walk(self, actions, complete: bool) -> Iterator[tuple[int, ...]]:
        if complete and not self.feasible:
            return
        if not complete and self.num_failure_sequences == 0:
            return
        if not complete and actions(0) == 0:  # nothing can be placed first: the empty order fails
            yield ()
            return
        full = self._full
        order: list[int] = []
        # stack of iterators over the remaining candidate actions, one per depth
        stack = [iter(parts_from_state(actions(0)))]
        state = 0
        while stack:
            a = next(stack[-1], None)
            if a is None:
                stack.pop()
                if order:
                    state &= ~(1 << order.pop())
                continue
            nxt = state | (1 << a)
            if complete:
                if nxt == full:
                    yield (*order, a)
                    continue
            else:
                if self._fcount(nxt) == 0:
                    continue
                m = actions(nxt)
                if m == 0:
                    if nxt != full:
                        yield (*order, a)
                    continue
            order.append(a)
            state = nxt
            stack.append(iter(parts_from_state(actions(nxt))))

    def _fcount(self, state: int) -> int:
        k, j = self._index(state)
        return int(self._fcounts[k][j]) if j >= 0 else 1

    def sequence(self, rank: int) -> tuple[int, ...]:
        """The complete order of lexicographic rank ``rank`` (0 <= rank < num_sequences), found from the
        counts without enumerating."""
        rank = int(rank)
        if not 0 <= rank < self.num_sequences:
            raise IndexError(f"rank {rank} out of range: {self.num_sequences} complete sequences")
        state, out = 0, []
        while state != self._full:
            for a in parts_from_state(self.expert_action_mask(state)):
                c = self.count(state | (1 << a))
                if rank < c:
                    out.append(a)
                    state |= 1 << a
                    break
                rank -= c
        return tuple(out)

    def sample_sequences(self, rng: np.random.Generator, k: int) -> list[tuple[int, ...]]:
        """``k`` complete orders drawn independently and exactly uniformly (with replacement) from all
        ``num_sequences``, by unranking uniform integers against the counts.

        :param rng: numpy Generator (the only source of randomness).
        :param k: number of orders.
        :returns: a list of ``k`` tuples; empty for an infeasible assembly.
        """
        if k < 0:
            raise ValueError(f"k={k} must be >= 0")
        if not self.feasible:
            return []
        return [self.sequence(_uniform_int(rng, self.num_sequences)) for _ in range(k)]

    def __repr__(self) -> str:
        return (
            f"Solution(num_parts={self.num_parts}, feasible={self.feasible}, "
            f"num_sequences={self.num_sequences}, reachable_states={self.num_reachable_states}, "
            f"failure_states={len(self.failure_states())})"
        )


def _search_python(table: ValidityTable):
    """The same layered search with Python ints over ``valid_actions`` (less overhead for small N)."""
    n = table.num_parts
    full = (1 << n) - 1
    valid_actions = table.valid_actions
    layers: list[list[int]] = [[0]]
    valid: dict[int, int] = {}
    for _ in range(n):
        nxt = set()
        for s in layers[-1]:
            m = valid_actions(s)
            valid[s] = m
            while m:
                low = m & -m
                nxt.add(s | low)
                m ^= low
        layers.append(sorted(nxt))
    count: dict[int, int] = {full: 1}
    fcount: dict[int, int] = {full: 0}
    expert: dict[int, int] = {full: 0}
    valid[full] = 0
    for layer in reversed(layers[:-1]):
        for s in layer:
            m = valid[s]
            c = fc = e = 0
            if m == 0:
                fc = 1
            while m:
                low = m & -m
                t = s | low
                ct = count[t]
                c += ct
                fc += fcount[t]
                if ct:
                    e |= low
                m ^= low
            count[s], fcount[s], expert[s] = c, fc, e
    cdtype = object if n > _INT64_MAX_PARTS else np.int64

    def arr(d, layer, dtype):
        return np.array([d[s] for s in layer], dtype=dtype)

    return (
        [np.array(layer, dtype=np.int64) for layer in layers],
        [arr(count, layer, cdtype) for layer in layers],
        [arr(fcount, layer, cdtype) for layer in layers],
        [arr(valid, layer, np.int64) for layer in layers],
        [arr(expert, layer, np.int64) for layer in layers],
    )


def _search_numpy(table: ValidityTable):
    """The layered search, vectorised per layer with ``valid_action_masks`` (for larger N)."""
    n = table.num_parts
    big = n > _INT64_MAX_PARTS
    cdtype = object if big else np.int64
    bits = np.int64(1) << np.arange(n, dtype=np.int64)

    # 1. forward: reachable states per layer and their valid actions
    layers: list[np.ndarray] = [np.zeros(1, dtype=np.int64)]
    valid_b: list[np.ndarray] = []  # (L_k, N) bool valid-action matrix per layer
    for k in range(n):
        states = layers[k]
        if states.size == 0:
            layers.append(states)
            valid_b.append(np.zeros((0, n), dtype=bool))
            continue
        m = table.valid_action_masks(states)
        valid_b.append(m)
        succ = (states[:, None] | bits[None, :])[m]
        layers.append(np.unique(succ))
    # 2. backward: complete and failure continuation counts, expert actions
    top = layers[n]
    counts: list[np.ndarray] = [np.zeros(0, dtype=cdtype)] * (n + 1)
    fcounts: list[np.ndarray] = [np.zeros(0, dtype=cdtype)] * (n + 1)
    counts[n] = np.ones(top.size, dtype=cdtype)  # top is empty or [full]
    fcounts[n] = np.zeros(top.size, dtype=cdtype)
    valid_masks: list[np.ndarray] = [np.zeros(0, dtype=np.int64)] * (n + 1)
    expert_masks: list[np.ndarray] = [np.zeros(0, dtype=np.int64)] * (n + 1)
    valid_masks[n] = np.zeros(top.size, dtype=np.int64)
    expert_masks[n] = np.zeros(top.size, dtype=np.int64)
    for k in range(n - 1, -1, -1):
        states, m, nxt = layers[k], valid_b[k], layers[k + 1]
        if states.size == 0:
            counts[k] = np.zeros(0, dtype=cdtype)
            fcounts[k] = np.zeros(0, dtype=cdtype)
            valid_masks[k] = expert_masks[k] = np.zeros(0, dtype=np.int64)
            continue
        succ = states[:, None] | bits[None, :]
        idx = np.searchsorted(nxt, succ)
        np.clip(idx, 0, max(nxt.size - 1, 0), out=idx)
        if nxt.size:
            c_succ = np.where(m, counts[k + 1][idx], 0)
            f_succ = np.where(m, fcounts[k + 1][idx], 0)
        else:
            c_succ = np.zeros(m.shape, dtype=cdtype)
            f_succ = np.zeros(m.shape, dtype=cdtype)
        vmask = m.astype(np.int64) @ bits
        counts[k] = c_succ.sum(axis=1).astype(cdtype)
        dead = vmask == 0  # incomplete here (k < n) with nothing placeable: a failure state
        fcounts[k] = np.where(dead, 1, f_succ.sum(axis=1)).astype(cdtype)
        expert_masks[k] = ((c_succ > 0) & m).astype(np.int64) @ bits
        valid_masks[k] = vmask

    return layers, counts, fcounts, valid_masks, expert_masks


def _uniform_int(rng: np.random.Generator, n: int) -> int:
    """Uniform integer in [0, n) for any positive Python int n (rejection on 62-bit words above int64)."""
    if n <= 2**62:
        return int(rng.integers(n))
    nbits = n.bit_length()
    while True:
        x = 0
        for _ in range((nbits + 61) // 62):
            x = (x << 62) | int(rng.integers(2**62))
        x >>= (nbits + 61) // 62 * 62 - nbits
        if x < n:
            return x


def solve_table(table: ValidityTable | FramesValidityTable) -> Solution:
    """Solve an assembly given its validity table of either level (pure; no MuJoCo)."""
    return Solution(table)


def solve(assembly: Assembly | Assembly3D, robot=None, *, checker=None, hold_budget: int = 1) -> Solution:
    """Solve an assembly of either level for a robot: its validity table from MuJoCo, then :func:`solve_table`.

    The assembly knows its level (``assembly.level``): a flat :class:`~asp_gym.assembly.Assembly` is checked by
    a :class:`~asp_gym.sim.checker.PlacementChecker`, a ``frames3d``
    :class:`~asp_gym.assembly3d.Assembly3D` by a :class:`~asp_gym.sim.checker3d.FramesChecker` with
    ``hold_budget``.

    :param assembly: the assembly.
    :param robot: robot name or :class:`~asp_gym.sim.robot.RobotSpec` (None: ``"iiwa7"``); ignored when
        ``checker`` is given.
    :param checker: a checker of the assembly's level to use (None: this process's checker of ``robot`` and
        the level, built on first use and reused, :data:`experts.checker_cache.CHECKERS`).
    :param hold_budget: frames3d only: how many placed clusters may be held at a time (>= 0); the flat level
        holds nothing and needs the default.
    :raises ValueError: for an object that is not an assembly, or a hold budget the level cannot take.
    """
    from experts.levels import level_of, table_of

    level = level_of(assembly)
    if isinstance(hold_budget, bool) or not isinstance(hold_budget, int) or hold_budget < 0:
        raise ValueError(f"solve: hold_budget={hold_budget!r} must be an integer >= 0")
    if level == "flat" and hold_budget != 1:
        raise ValueError(f"solve: hold_budget={hold_budget}: a flat assembly holds nothing; leave it at 1")
    if checker is None:
        from experts.checker_cache import CHECKERS

        checker = CHECKERS.get(robot, level)
    return solve_table(table_of(checker, assembly, hold_budget))
