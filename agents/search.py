"""Sequence search over learned step probabilities (thesis Sec. 4.4, Algorithm 1).

Algorithm 1 is a depth-first traversal of the assembly state tree: from the initial state, follow every
not-yet-placed part whose predicted probability passes the threshold, recurse, and keep the paths that
place all N parts. Each complete sequence is scored by its sequence score, the minimum step probability
along it (Eq. 4.12; the product is an option).

:func:`search_sequences` returns exactly the sequences of Algorithm 1 (ranked by sequence score) for any
step-probability function, but computes them faster:

* the network's output depends only on the state (the Markov property the thesis relies on), so states
  reached by different orders are evaluated once (memoised by bitmask; the tree becomes a DAG of
  subsets);
* the frontier is evaluated in batches of up to ``batch_states`` states per forward pass, deepest
  states first, with small batches (``dive_states``) until a complete sequence is reached (so a first
  plan appears early, as in a depth-first search, which matters when a ``time_budget`` cuts the
  search);
* the complete sequences are then enumerated best first: a backward pass gives, for every explored
  state, the best score any completion can reach, which is an exact bound for the min (and the product)
  score, so a priority queue emits sequences in non-increasing score order and ``max_sequences`` keeps
  the true top ones.

Deviations from the pseudo code: parts already placed are never followed (Algorithm 1 iterates over all
part nodes; following a placed part would not change the state and would not terminate).
Planning is model-only, as in the thesis; ``validate=table`` optionally prunes actions that the
:class:`~asp_gym.core.ValidityTable` rejects. :class:`SearchConfig` holds the search options;
:class:`agents.bc_policy.BCPolicy` plans with it.
"""

from __future__ import annotations

import heapq
import time
from dataclasses import asdict, dataclass, field

from asp_gym.checks import check_float, check_int

__all__ = ["SearchConfig", "PlannedSequence", "PlanResult", "search_sequences", "HEADS", "DEFAULT_THRESHOLDS",
           "SCORE_FUNCTIONS"]

SCORE_FUNCTIONS = ("min", "product")
"""Choices of :attr:`SearchConfig.score`."""
HEADS = ("network", "validity", "network_min_validity")
"""Choices of :attr:`SearchConfig.head`: which step probability a policy follows."""
DEFAULT_THRESHOLDS = {"network": 0.5, "validity": 0.5, "network_min_validity": 0.05}
"""Default threshold per head: the thesis's 0.5 for the network alone and for the validity model; with
both, the network only ranks and steers, so ``"network_min_validity"`` follows every part it does not rule
out (0.05)."""


@dataclass(frozen=True)
class SearchConfig:
    """How a policy plans: which step probability, which threshold, how far to search.

    :param head: which step probability to follow (one of :data:`HEADS`): ``"network"`` (the thesis: the
        network's probability that placing the part agrees with the expert), ``"validity"`` (the learned
        validity model's probability that the placement is valid for the robot; the network is not
        used) or ``"network_min_validity"`` (the smaller of the two). None: ``"validity"`` when the
        policy has a validity model (measured best), else ``"network"``.
    :param threshold: follow parts whose probability is ``>= threshold`` (lambda; None: the head's
        :data:`DEFAULT_THRESHOLDS`).
    :param max_sequences: return at most this many complete sequences (the top ones); None for all.
    :param time_budget_s: wall-time limit of a plan [s]; the search stops expanding when it is spent and
        returns the best sequences among the explored states (at least the first one found, if any).
    :param score: sequence score, ``"min"`` (thesis Eq. 4.12) or ``"product"`` of the step probabilities.
    :param fallback_thresholds: lower thresholds to retry with, in order, while no complete sequence was
        found (not in the thesis, whose planner returns nothing then); evaluations are reused.
    :param batch_states: states per batched evaluation.
    :param dive_states: states per evaluation until the first complete sequence is reached (small, so
        that a first plan exists early when a time budget cuts the search).
    :param max_states: optional cap on evaluated states.
    """

    head: str | None = field(default=None, metadata={"choices": (None, *HEADS)})
    threshold: float | None = None
    max_sequences: int | None = 1000
    time_budget_s: float | None = None
    score: str = field(default="min", metadata={"choices": SCORE_FUNCTIONS})
    fallback_thresholds: tuple[float, ...] = ()
    batch_states: int = 128
    dive_states: int = 4
    max_states: int | None = None

    def __post_init__(self) -> None:
        where = "SearchConfig"
        if self.head is not None and self.head not in HEADS:
            raise ValueError(f"{where}: head={self.head!r} is not one of {HEADS}")
        if self.score not in SCORE_FUNCTIONS:
            raise ValueError(f"{where}: score={self.score!r} is not one of {SCORE_FUNCTIONS}")
        check_float(f"{where}.threshold", self.threshold, lo=0.0, hi=1.0, optional=True)
        if isinstance(self.fallback_thresholds, (str, bytes)) or not hasattr(self.fallback_thresholds, "__iter__"):
            raise ValueError(f"{where}.fallback_thresholds={self.fallback_thresholds!r}: must be a sequence of "
                             "numbers in [0, 1]")
        for t in self.fallback_thresholds:
            check_float(f"{where}.fallback_thresholds", t, lo=0.0, hi=1.0)
        check_int(f"{where}.max_sequences", self.max_sequences, lo=1, optional=True, hint="None for all")
        check_int(f"{where}.batch_states", self.batch_states, lo=1)
        check_int(f"{where}.dive_states", self.dive_states, lo=1)
        check_int(f"{where}.max_states", self.max_states, lo=1, optional=True)
        check_float(f"{where}.time_budget_s", self.time_budget_s, lo=0.0, lo_open=True, optional=True)
        object.__setattr__(self, "fallback_thresholds", tuple(float(t) for t in self.fallback_thresholds))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["fallback_thresholds"] = list(self.fallback_thresholds)
        return d


@dataclass(frozen=True)
class PlannedSequence:
    """One complete planned sequence.

    :param sequence: part indices in placement order.
    :param score: sequence score (min or product of ``step_probs``).
    :param step_probs: the network's probability of each step in its state.
    """

    sequence: tuple[int, ...]
    score: float
    step_probs: tuple[float, ...]


class PlanResult(list):
    """A list of :class:`PlannedSequence` (best first) with search statistics.

    :ivar states_evaluated: number of states the network evaluated.
    :ivar forward_passes: number of batched forward passes.
    :ivar elapsed_s: wall time of the call [s].
    :ivar exhaustive: True when the whole threshold-filtered state tree was explored and every complete
        sequence was returned (no time budget, state or sequence cap cut the search).
    :ivar stopped_by: None, ``"time_budget"``, ``"max_states"`` or ``"max_sequences"``.
    """

    def __init__(self, items=(), *, states_evaluated=0, forward_passes=0, elapsed_s=0.0, exhaustive=True,
                 stopped_by=None):
        super().__init__(items)
        self.states_evaluated = states_evaluated
        self.forward_passes = forward_passes
        self.elapsed_s = elapsed_s
        self.exhaustive = exhaustive
        self.stopped_by = stopped_by

    @property
    def best(self) -> PlannedSequence | None:
        return self[0] if self else None


def search_sequences(
    evaluate,
    num_parts: int,
    *,
    threshold: float = 0.5,
    config: SearchConfig | None = None,
    validate=None,
    time_budget_s: float | None = None,
) -> PlanResult:
    """Algorithm 1 over any step-probability function, at one threshold (the core of ``BCPolicy.plan``).

    :param evaluate: ``evaluate(states: list[int]) -> array (len(states), num_parts)`` of probabilities.
    :param num_parts: N.
    :param threshold: follow parts whose probability is ``>= threshold`` (lambda).
    :param config: the other search options (:class:`SearchConfig`; its ``head``, ``threshold`` and
        ``fallback_thresholds`` are the caller's business).
    :param validate: optional :class:`~asp_gym.core.ValidityTable`: prune the actions it rejects.
    :param time_budget_s: wall-time limit [s] of this call (default: ``config.time_budget_s``).
    """
    cfg = config or SearchConfig()
    max_sequences, score = cfg.max_sequences, cfg.score
    batch_states, max_states, dive_states = cfg.batch_states, cfg.max_states, cfg.dive_states
    time_budget = cfg.time_budget_s if time_budget_s is None else time_budget_s
    t0 = time.perf_counter()
    deadline = None if time_budget is None else t0 + float(time_budget)
    lam = float(threshold)
    agg = min if score == "min" else _product
    n = int(num_parts)
    full = (1 << n) - 1
    if validate is not None and validate.num_parts != n:
        raise ValueError(f"validate: the table has {validate.num_parts} parts, the assembly {n}")
    calls = 0

    def edges(s: int, p) -> list[tuple[int, float]]:
        ok = validate.valid_actions(s) if validate is not None else full
        return [(a, float(p[a])) for a in range(n)
                if not (s >> a) & 1 and (ok >> a) & 1 and p[a] >= lam]

    # ---- search: evaluate reachable states, deepest first, batched
    out_edges: dict[int, list[tuple[int, float]]] = {}
    score_to: dict[int, float] = {0: 1.0}
    heap: list[tuple[int, float, int]] = [(0, -1.0, 0)]
    stopped = None
    complete_seen = n == 0
    while heap:
        if deadline is not None and time.perf_counter() > deadline:
            stopped = "time_budget"
            break
        if max_states is not None and len(out_edges) >= max_states:
            stopped = "max_states"
            break
        batch: list[int] = []
        seen: set[int] = set()
        limit = batch_states if complete_seen else min(batch_states, max(1, dive_states))
        if max_states is not None:
            limit = min(limit, max_states - len(out_edges))
        while heap and len(batch) < limit:
            _, _, s = heapq.heappop(heap)
            if s in out_edges or s in seen:
                continue
            seen.add(s)
            batch.append(s)
        if not batch:
            break
        probs = evaluate(batch)
        calls += 1
        for s, p in zip(batch, probs, strict=True):
            es = edges(s, p)
            out_edges[s] = es
            base = score_to[s]
            depth = s.bit_count() + 1
            for a, pa in es:
                c = s | (1 << a)
                if c == full:
                    complete_seen = True
                    continue
                if c in out_edges:
                    continue
                sc = agg(base, pa)
                if sc > score_to.get(c, -1.0):
                    score_to[c] = sc
                    heapq.heappush(heap, (-depth, -sc, c))

    # ---- best score-to-go of every explored state (None: no complete continuation explored)
    togo: dict[int, float | None] = {full: 1.0}

    def best_to_go(s: int) -> float | None:
        if s in togo:
            return togo[s]
        best = None
        for a, pa in out_edges.get(s, ()):
            t = best_to_go(s | (1 << a))
            if t is not None:
                v = agg(pa, t)
                if best is None or v > best:
                    best = v
        togo[s] = best
        return best

    # ---- complete sequences, best first (the bound agg(score so far, best to go) is exact)
    results: list[PlannedSequence] = []
    root = best_to_go(0) if 0 in out_edges else None
    if root is not None:
        pq: list = [(-root, (), 0, 1.0, ())]
        while pq:
            if max_sequences is not None and len(results) >= max_sequences:
                stopped = stopped or "max_sequences"
                break
            if results and deadline is not None and time.perf_counter() > deadline:
                stopped = stopped or "time_budget"
                break
            _, seq, s, sc, probs = heapq.heappop(pq)
            if s == full:
                results.append(PlannedSequence(seq, sc, probs))
                continue
            for a, pa in out_edges[s]:
                c = s | (1 << a)
                t = 1.0 if c == full else togo.get(c)
                if t is None:
                    continue
                nsc = agg(sc, pa)
                heapq.heappush(pq, (-agg(nsc, t), seq + (a,), c, nsc, probs + (pa,)))
    return PlanResult(results, states_evaluated=len(out_edges), forward_passes=calls,
                      elapsed_s=time.perf_counter() - t0, exhaustive=stopped is None, stopped_by=stopped)


def _product(a: float, b: float) -> float:
    return a * b
