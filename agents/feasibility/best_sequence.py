"""The best sequence score of an assembly (thesis Eq. 4.12: the largest, over complete orders, of the
smallest step probability along the order), within a bounded budget of evaluated states.

Two ways to compute it, with the same result wherever both run (a property test checks it):

* :func:`exact_best_sequence`: dynamic programming over all ``2^N`` states at once (one batched
  evaluation), ``best(full) = 1``, ``best(s) = max over unplaced a of min(p(a | s), best(s + a))``. Its
  memory and time grow as ``2^N``, so it is used up to :data:`EXACT_MAX_PARTS` parts only.
* :func:`best_sequence`: the planner's best-first search (:func:`agents.search.search_sequences`, reused
  as it is) driven by a bisection on its threshold. A search at threshold ``lambda`` follows only steps with
  ``p >= lambda``; when it explores its whole pruned tree it proves the best score (if it found an order,
  that order is the best of all; if not, every order scores below ``lambda``). The driver starts from the
  search's depth-first dive at threshold 0 (a first complete order), then searches at thresholds between
  the best score found and a proved upper bound, until a search proves the best score or
  ``max_states`` states have been expanded.

When the budget cuts the search, the score is a **lower bound**: the score of a complete order that was
found (``BestSequence.sequence``), at most the true best sequence score, which is itself at most
``BestSequence.upper_bound``; ``BestSequence.exact`` says which case it is. The budget counts states, not
seconds, so a score never depends on the machine's speed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from agents.search import SearchConfig, search_sequences

__all__ = ["BestSequence", "best_sequence", "exact_best_sequence", "exact_or_searched", "EXACT_MAX_PARTS",
           "SEARCH_MAX_STATES"]

EXACT_MAX_PARTS = 12
"""Up to this many parts the best sequence score of the learned validity model is computed exactly by
dynamic programming over all ``2^N`` states (4,096 states at 12 parts, faster than the search there)."""

SEARCH_MAX_STATES = 20_000
"""Default budget of :func:`best_sequence`: states expanded by the searches, in all (a few seconds and a
few MB for a 24-part assembly)."""

_PROBE_STATES_PER_PART = 16  # budget of a bisection probe, per part: a dive reaches a complete order after
#                              about 4 states per part when one exists above the probe's threshold
_PROBES = 10  # bisection probes before the driver raises the threshold step by step
_TOLERANCE = 1e-6  # no bisection probe below this gap between the best score found and the ceiling


@dataclass(frozen=True)
class BestSequence:
    """The best complete order found and what is known of the best sequence score.

    :param score: the sequence score of ``sequence`` (its smallest step probability); the best sequence
        score when ``exact``, else a lower bound of it.
    :param sequence: the part indices in placement order.
    :param exact: True when ``score`` is proved to be the best over every complete order.
    :param upper_bound: a proved upper bound of the best sequence score (``score`` when ``exact``).
    :param states: states expanded to find it (``2^N`` for the dynamic programme).
    """

    score: float
    sequence: tuple[int, ...]
    exact: bool
    upper_bound: float
    states: int


def exact_best_sequence(probabilities: np.ndarray) -> BestSequence:
    """The best sequence score by dynamic programming over every state.

    :param probabilities: step probabilities (2^N, N) of every state (row ``s`` is the state whose bit
        ``a`` says part ``a`` is placed).
    """
    p = np.asarray(probabilities, dtype=np.float64)
    n = p.shape[1]
    if p.shape[0] != 1 << n:
        raise ValueError(f"exact_best_sequence: probabilities have shape {p.shape}; expected (2^N, N) = "
                         f"({1 << n}, {n})")
    states = np.arange(1 << n, dtype=np.int64)
    best = np.zeros(1 << n, dtype=np.float64)
    best[-1] = 1.0
    popcount = np.zeros(1 << n, dtype=np.int64)
    for a in range(n):
        popcount += (states >> a) & 1
    bits = np.int64(1) << np.arange(n, dtype=np.int64)
    for k in range(n - 1, -1, -1):
        idx = states[popcount == k]
        succ = idx[:, None] | bits[None, :]
        placed = (idx[:, None] & bits[None, :]) != 0
        cand = np.where(placed, -1.0, np.minimum(p[idx], best[succ]))
        best[idx] = cand.max(axis=1)
    seq = []
    s = 0
    while n and s != (1 << n) - 1:  # follow a maximising step from the empty state
        cand = np.where((s & bits) != 0, -1.0, np.minimum(p[s], best[s | bits]))
        a = int(cand.argmax())
        seq.append(a)
        s |= 1 << a
    score = float(best[0])
    return BestSequence(score, tuple(seq), True, score, 1 << n)


def best_sequence(step: Callable[[list[int]], np.ndarray], num_parts: int, *,
                  max_states: int = SEARCH_MAX_STATES) -> BestSequence:
    """The best sequence score of a step-probability function, by the planner's search under a budget.

    :param step: ``step(states) -> (len(states), num_parts)`` step probabilities in [0, 1] (each state is
        evaluated once: results are cached here).
    :param num_parts: N.
    :param max_states: budget: the most states the searches expand, in all (>= 1).
    :raises ValueError: for a budget below 1.
    """
    if isinstance(max_states, bool) or not isinstance(max_states, (int, np.integer)) or max_states < 1:
        raise ValueError(f"best_sequence: max_states={max_states!r} must be an integer >= 1")
    n = int(num_parts)
    if n == 0:
        return BestSequence(1.0, (), True, 1.0, 0)
    cache: dict[int, np.ndarray] = {}

    def evaluate(states: Sequence[int]) -> np.ndarray:
        todo = [s for s in states if s not in cache]
        if todo:
            for s, p in zip(todo, np.asarray(step(todo), dtype=np.float64), strict=True):
                cache[s] = p
        return np.stack([cache[s] for s in states])

    spent = 0

    def search(threshold: float, cap: int):
        nonlocal spent
        res = search_sequences(evaluate, n, threshold=threshold,
                               config=SearchConfig(max_sequences=1, max_states=max(1, cap)))
        spent += res.states_evaluated
        return res.best, res.stopped_by in (None, "max_sequences")  # the whole pruned tree was explored

    # every order passes threshold 0: the search's depth-first dive reaches a first complete order
    found, complete = search(0.0, min(max_states, 8 * n + 8))
    upper = float(evaluate([0])[0].max())  # every order's first step is taken in the empty state
    if found is None:  # a budget too small for even one complete order: no order known
        return BestSequence(0.0, (), False, upper, spent)
    if complete:
        return BestSequence(found.score, found.sequence, True, found.score, spent)
    # bisection probes (small budgets) between the best score found and the ceiling: the proved upper bound,
    # or a threshold at which a probe found nothing
    ceiling = upper
    cap = min(max_states, _PROBE_STATES_PER_PART * (n + 1))
    exact = False
    for _ in range(_PROBES):
        if spent >= max_states or found.score >= upper or ceiling - found.score <= _TOLERANCE:
            break
        lam = max(math.nextafter(found.score, math.inf), 0.5 * (found.score + ceiling))
        better, complete = search(lam, min(cap, max_states - spent))
        if better is not None:
            found = better  # its score is >= lam > the previous one
            if complete:
                return BestSequence(found.score, found.sequence, True, found.score, spent)
            if found.score >= ceiling:
                ceiling = upper
        elif complete:  # no order scores >= lam
            upper = ceiling = math.nextafter(lam, -math.inf)
        else:
            ceiling = lam
    # then raise the threshold just above the best score found, doubling the budget whenever a search finds
    # nothing better, until one explores its whole tree (which proves the score) or the budget is spent
    while spent < max_states and found.score < upper:
        better, complete = search(math.nextafter(found.score, math.inf), min(cap, max_states - spent))
        if better is not None:
            found = better
        else:
            cap *= 2
        if complete:  # ``better`` is the best order, or none scores above ``found``
            exact = True
            break
    if exact or found.score >= upper:
        exact, upper = True, found.score
    return BestSequence(found.score, found.sequence, exact, max(upper, found.score), spent)


def exact_or_searched(step: Callable[[Sequence[int]], np.ndarray], num_parts: int, *, max_states: int,
                      exact_max_parts: int = EXACT_MAX_PARTS) -> BestSequence:
    """The best sequence of a step-probability function: exact over all ``2**N`` states
    (:func:`exact_best_sequence`) up to ``exact_max_parts`` parts, else :func:`best_sequence` under the
    ``max_states`` budget (a lower bound when the budget cuts it).

    :param step: ``step(states) -> (len(states), num_parts)`` step probabilities in [0, 1].
    :param num_parts: N.
    :param max_states: the search's budget of expanded states (above ``exact_max_parts`` parts).
    :param exact_max_parts: the largest assembly scored exactly (0: always the search, for step functions
        whose every state costs a network forward pass).
    """
    n = int(num_parts)
    if n <= exact_max_parts:
        return exact_best_sequence(step(range(1 << n)))
    return best_sequence(step, n, max_states=max_states)
