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

:func:`plan` is the planner: Algorithm 1 over any :class:`~agents.step_scores.StepScorer` (the step
probabilities of one assembly, memoised over the fallback thresholds). Planning is model-only, as in the
thesis, unless the scorer is privileged (e.g. ``Pruned(scorer, TableMask(table))`` prunes the actions the
simulator's :class:`~asp_gym.core.ValidityTable` rejects). :class:`SearchConfig` holds the search options.
"""

from __future__ import annotations

import heapq
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from agents.runtime import torch_threads
from agents.step_scores import HEADS, StepScorer
from asp_gym.checks import check_float, check_int

__all__ = ["SearchConfig", "PlannedSequence", "PlanResult", "plan", "search_sequences", "SCORE_FUNCTIONS"]

SCORE_FUNCTIONS = ("min", "product")
"""Choices of :attr:`SearchConfig.score`."""


@dataclass(frozen=True)
class SearchConfig:
    """How a policy plans: which step probability, which threshold, how far to search.

    :param head: which step probability a :class:`~agents.bc_policy.BCPolicy` follows, a name of the
        registry :data:`~agents.step_scores.HEAD_REGISTRY`: ``"network"`` (the thesis: the network's
        probability that placing the part agrees with the expert), ``"validity"`` (the learned validity
        model's probability that the placement is valid for the robot; the network is not used) or
        ``"network_min_validity"`` (the smaller of the two). None: ``"validity"`` when the policy has a
        validity model (measured best), else ``"network"``. :func:`plan` does not read it.
    :param threshold: follow parts whose probability is ``>= threshold`` (lambda; None: the scorer's
        ``default_threshold``, for a head its registry default).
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
    :param plan_threads: torch intra-op threads while a plan runs (None: leave torch's setting). One by default:
        next to another CPU-bound process two threads planned 3-4x slower on this project's 2-core machine, on
        an idle one about as fast (``benchmarks/results/plan_threads.md``).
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
    plan_threads: int | None = 1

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
        check_int(f"{where}.plan_threads", self.plan_threads, lo=1, optional=True)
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
    :param step_probs: the step probability of each step in its state (from the scorer).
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


def plan(scorer: StepScorer, assembly, config: SearchConfig | None = None, *, obs=None, start: int = 0) -> PlanResult:
    """Complete sequences of Algorithm 1 over a scorer's step probabilities, ranked by sequence score (best
    first): THE planner (``BCPolicy.plan``, :class:`~agents.search_agent.SearchAgent` and the evaluation
    call it).

    :param scorer: any :class:`~agents.step_scores.StepScorer`.
    :param assembly: the assembly (what the scorer accepts: an :class:`~asp_gym.assembly.Assembly`; the
        network alone also takes its ``AssemblyGraph``, ``AssemblyTensors`` or an env observation).
    :param config: the search options (default :class:`SearchConfig`); its ``threshold`` (None: the
        scorer's ``default_threshold``), then its ``fallback_thresholds`` while no sequence is found (each
        state is evaluated once over all of them); its ``head`` is a policy's business and not read here.
    :param obs: the env observation, when planning inside an episode (see ``StepScorer.for_assembly``).
    :param start: plan the rest of an episode from this state (bitmask of the placed parts): the sequences
        hold the unplaced parts (their own indices).
    """
    cfg = config or SearchConfig()
    with torch_threads(cfg.plan_threads):
        return _plan(scorer, assembly, cfg, obs, start)


def _plan(scorer: StepScorer, assembly, cfg: SearchConfig, obs, start: int) -> PlanResult:
    lam0 = cfg.threshold if cfg.threshold is not None else scorer.default_threshold
    t0 = time.perf_counter()
    step = scorer.for_assembly(assembly, obs)
    cache: dict[int, np.ndarray] = {}
    rest = [a for a in range(step.num_parts) if not (start >> a) & 1]

    def evaluate(states: list[int]) -> np.ndarray:
        todo = [s for s in states if s not in cache]
        if todo:
            full = todo if not start else [start | _lift(s, rest) for s in todo]
            probs = step(full) if not start else step(full)[:, rest]
            for s, p in zip(todo, probs, strict=True):
                cache[s] = p
        return np.stack([cache[s] for s in states])

    res = PlanResult()
    for lam in (float(lam0), *cfg.fallback_thresholds):
        budget = None
        if cfg.time_budget_s is not None:
            budget = max(1e-9, float(cfg.time_budget_s) - (time.perf_counter() - t0))
        res = search_sequences(evaluate, len(rest), threshold=lam, config=cfg, time_budget_s=budget)
        if len(res) or res.stopped_by == "time_budget":
            break
    if start:
        res[:] = [PlannedSequence(tuple(rest[j] for j in p.sequence), p.score, p.step_probs) for p in res]
    res.forward_passes = step.forward_passes
    res.states_evaluated = len(cache)
    res.elapsed_s = time.perf_counter() - t0
    return res


def _lift(sub_state: int, rest: list[int]) -> int:
    """The state over all parts of a state over the parts ``rest`` (bit j = part ``rest[j]``)."""
    return sum(1 << rest[j] for j in range(len(rest)) if (sub_state >> j) & 1)


def search_sequences(
    evaluate,
    num_parts: int,
    *,
    threshold: float = 0.5,
    config: SearchConfig | None = None,
    time_budget_s: float | None = None,
) -> PlanResult:
    """Algorithm 1 over any step-probability function, at one threshold: the engine under :func:`plan`.

    Three phases: :func:`_explore` (evaluate the reachable states, deepest first, batched),
    :func:`_best_to_go` (the best score any completion of each explored state reaches) and
    :func:`_best_first` (the complete sequences in non-increasing score order).

    :param evaluate: ``evaluate(states: list[int]) -> array (len(states), num_parts)`` of probabilities.
    :param num_parts: N.
    :param threshold: follow parts whose probability is ``>= threshold`` (lambda).
    :param config: the other search options (:class:`SearchConfig`; its ``head``, ``threshold`` and
        ``fallback_thresholds`` are the caller's business).
    :param time_budget_s: wall-time limit [s] of this call (default: ``config.time_budget_s``).
    """
    cfg = config or SearchConfig()
    time_budget = cfg.time_budget_s if time_budget_s is None else time_budget_s
    t0 = time.perf_counter()
    deadline = None if time_budget is None else t0 + float(time_budget)
    agg = min if cfg.score == "min" else _product
    n = int(num_parts)
    full = (1 << n) - 1
    explored = _explore(evaluate, n, float(threshold), agg, cfg, deadline)
    out_edges, stopped = explored.out_edges, explored.stopped
    results: list[PlannedSequence] = []
    togo: dict[int, float | None] = {full: 1.0}
    if 0 in out_edges and _best_to_go(0, out_edges, togo, agg) is not None:
        results, cut = _best_first(out_edges, togo, full, agg, cfg.max_sequences, deadline)
        stopped = stopped or cut
    return PlanResult(results, states_evaluated=len(out_edges), forward_passes=explored.calls,
                      elapsed_s=time.perf_counter() - t0, exhaustive=stopped is None, stopped_by=stopped)


@dataclass
class _Explored:
    """What :func:`_explore` found: the followed edges ``(part, probability)`` of every evaluated state,
    the number of ``evaluate`` calls and why it stopped early (None: it did not)."""

    out_edges: dict[int, list[tuple[int, float]]]
    calls: int
    stopped: str | None


def _explore(evaluate, n: int, lam: float, agg, cfg: SearchConfig, deadline: float | None) -> _Explored:
    """Phase 1: evaluate the reachable states of the threshold-filtered tree, deepest first (then by score
    so far), in batches (small ones until a complete sequence is reached)."""
    batch_states, max_states, dive_states = cfg.batch_states, cfg.max_states, cfg.dive_states
    full = (1 << n) - 1
    out_edges: dict[int, list[tuple[int, float]]] = {}
    score_to: dict[int, float] = {0: 1.0}
    heap: list[tuple[int, float, int]] = [(0, -1.0, 0)]
    stopped = None
    calls = 0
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
            es = [(a, float(p[a])) for a in range(n) if not (s >> a) & 1 and p[a] >= lam]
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
    return _Explored(out_edges, calls, stopped)


def _best_to_go(s: int, out_edges: dict[int, list[tuple[int, float]]], togo: dict[int, float | None],
                agg) -> float | None:
    """Phase 2: the best score any explored completion of state ``s`` reaches (None: none explored),
    memoised in ``togo`` (which holds the complete state's 1.0)."""
    if s in togo:
        return togo[s]
    best = None
    for a, pa in out_edges.get(s, ()):
        t = _best_to_go(s | (1 << a), out_edges, togo, agg)
        if t is not None:
            v = agg(pa, t)
            if best is None or v > best:
                best = v
    togo[s] = best
    return best


def _best_first(out_edges: dict[int, list[tuple[int, float]]], togo: dict[int, float | None], full: int, agg,
                max_sequences: int | None, deadline: float | None) -> tuple[list[PlannedSequence], str | None]:
    """Phase 3: the complete sequences, best first (the bound ``agg(score so far, best to go)`` is exact),
    and why the enumeration stopped early (None: it did not)."""
    results: list[PlannedSequence] = []
    pq: list = [(-togo[0], (), 0, 1.0, ())]
    while pq:
        if max_sequences is not None and len(results) >= max_sequences:
            return results, "max_sequences"
        if results and deadline is not None and time.perf_counter() > deadline:
            return results, "time_budget"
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
    return results, None


def _product(a: float, b: float) -> float:
    return a * b
