"""Sequence planning with a trained network (thesis Sec. 4.4, Algorithm 1) and the BC policy.

Algorithm 1 is a depth-first traversal of the assembly state tree: from the initial state, follow every
not-yet-placed part whose predicted probability passes the threshold, recurse, and keep the paths that
place all N parts. Each complete sequence is scored by its sequence score, the minimum step probability
along it (Eq. 4.12; the product is an option).

:meth:`BCPolicy.plan` returns exactly the sequences of Algorithm 1 (ranked by sequence score) but
computes them faster:

* the network's output depends only on the state (the Markov property the thesis relies on), so states
  reached by different orders are evaluated once (memoised by bitmask; the tree becomes a DAG of
  subsets);
* the frontier is evaluated in batches of up to ``batch_states`` states per forward pass, deepest
  states first, with small batches (``dive_states``) until a complete sequence is reached (so a first
  plan appears early, as in a depth-first search, which matters when a ``time_budget`` cuts the
  search); the state-independent surface blocks run once per plan;
* the complete sequences are then enumerated best first: a backward pass gives, for every explored
  state, the best score any completion can reach, which is an exact bound for the min (and the product)
  score, so a priority queue emits sequences in non-increasing score order and ``max_sequences`` keeps
  the true top ones.

Deviations from the pseudo code: parts already placed are never followed (Algorithm 1 iterates over all
part nodes; following a placed part would not change the state and would not terminate).
Planning is model-only, as in the thesis; ``validate=table`` optionally prunes actions that the
:class:`~asp_gym.core.ValidityTable` rejects.

Step probabilities (``BCPolicy(head=...)``, not in the thesis): ``"expert"`` is the network's output,
the probability that a part is an expert action (the thesis). A policy may carry a learned
:class:`~agents.validity_model.ValidityModel`, which predicts from the part poses whether a placement is
valid for the robot; ``"valid"`` follows that prediction alone (the network is then not used) and
``"min"`` the smaller of the two (the network ranks and steers the search). A complete sequence is an
expert sequence exactly when each of its steps is valid, so either retrieves the executable sequences;
measured on this environment, ``"valid"`` is both the more accurate and the faster (see the README).
"""

from __future__ import annotations

import heapq
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from agents.checkpoint import load_checkpoint, save_checkpoint
from agents.graph_data import AssemblyTensors, DenseBatch, collate, state_flags
from agents.model import GraphAssemblyNetwork
from agents.validity_model import ValidityModel
from asp_gym.assembly import Assembly

__all__ = ["PlannedSequence", "PlanResult", "BCPolicy", "search_sequences", "SCORE_FUNCTIONS", "POLICY_MODES",
           "HEADS", "DEFAULT_THRESHOLDS"]

SCORE_FUNCTIONS = ("min", "product")
POLICY_MODES = ("greedy", "plan")
HEADS = ("expert", "valid", "min")
"""Step-probability choices of :class:`BCPolicy` (``head``)."""
DEFAULT_THRESHOLDS = {"expert": 0.5, "valid": 0.5, "min": 0.05}
"""Default planner threshold per head: the thesis's 0.5 for the network alone; with a validity model the
network only ranks and steers, so ``"min"`` follows every part it does not rule out (0.05)."""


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


class _Evaluator:
    """Batched network evaluation of states of one assembly (static tensors and shared layers cached)."""

    def __init__(self, model: GraphAssemblyNetwork, tensors: AssemblyTensors, generator=None) -> None:
        self.model = model
        self.n = tensors.num_parts
        tmpl = collate([tensors], [0], [0], features=model.config.features, generator=generator)
        self.tmpl = tmpl
        self.pstatic = tmpl.x_part[:, :, 1:]
        with torch.inference_mode():
            self.shared = model.shared_surfaces(tmpl)
        self.calls = 0

    def __call__(self, states: Sequence[int]) -> np.ndarray:
        b = len(states)
        t = self.tmpl
        flags = state_flags(torch.as_tensor(list(states), dtype=torch.long), self.n)
        batch = DenseBatch(
            x_surface=t.x_surface, relation=t.relation, surface_mask=t.surface_mask, surface_part=t.surface_part,
            graph_index=torch.zeros(b, dtype=torch.long),
            x_part=torch.cat([flags.unsqueeze(-1), self.pstatic.expand(b, -1, -1)], dim=-1),
            part_mask=torch.ones(b, self.n, dtype=torch.bool),
        )
        with torch.inference_mode():
            p = torch.sigmoid(self.model.forward_dense(batch, self.shared))
        self.calls += 1
        return p.numpy().astype(np.float64)


class BCPolicy:
    """A trained Graph Assembly Network as a planner (:meth:`plan`) and as a step-by-step policy (:meth:`act`).

    :param model: the network (put in eval mode).
    :param threshold: default probability threshold lambda of :meth:`plan` and of ``mode="plan"``
        (None: :data:`DEFAULT_THRESHOLDS` of the head; 0.5 for ``"expert"``).
    :param mode: how :meth:`act` chooses: ``"greedy"`` (default) the unplaced part with the highest
        probability in the current state; ``"plan"`` plan once at the start of an episode and replay the
        top-ranked sequence (falls back to greedy if the episode leaves it).
    :param use_action_mask: let :meth:`act` restrict its choice to ``info["action_mask"]`` (off by default:
        the thesis's planner is model-only).
    :param plan_options: keyword arguments for :meth:`plan` in ``mode="plan"``.
    :param train_info: training history and settings (kept in checkpoints).
    :param validity: optional learned :class:`~agents.validity_model.ValidityModel` (kept in checkpoints).
    :param head: step probability of :meth:`plan`, :meth:`act` and :meth:`probabilities` (see
        :data:`HEADS` and the module docstring); default ``"valid"`` with a validity model (measured best:
        benchmarks/sequence_prediction.py ``--validity``, planning_time.py), else ``"expert"`` (the thesis's).
    """

    def __init__(self, model: GraphAssemblyNetwork, *, threshold: float | None = None, mode: str = "greedy",
                 use_action_mask: bool = False, plan_options: Mapping[str, Any] | None = None,
                 train_info: dict[str, Any] | None = None, validity: ValidityModel | None = None,
                 head: str | None = None) -> None:
        if mode not in POLICY_MODES:
            raise ValueError(f"mode={mode!r} is not one of {POLICY_MODES}")
        if head is None:
            head = "valid" if validity is not None else "expert"
        self.validity = validity.eval() if validity is not None else None
        self._check_head(head)
        self.head = head
        threshold = DEFAULT_THRESHOLDS[head] if threshold is None else threshold
        self.model = model.eval()
        self.threshold = float(threshold)
        self.mode = mode
        self.use_action_mask = bool(use_action_mask)
        self.plan_options = dict(plan_options or {})
        self.train_info = train_info or {}
        self._episode_plan: tuple[int, ...] | None = None

    @property
    def config(self):
        return self.model.config

    # ------------------------------------------------------------------------------- persistence
    def save(self, path: str | os.PathLike, meta: dict[str, Any] | None = None):
        """Write a checkpoint (weights + config + versions + training info) to ``path``."""
        m = {"policy": {"threshold": self.threshold, "mode": self.mode, "use_action_mask": self.use_action_mask,
                        "head": self.head},
             "train_info": _plain(self.train_info)}
        if meta:
            m.update(_plain(meta))
        if self.validity is not None:
            m["validity_model"] = self.validity.to_plain()
        return save_checkpoint(path, self.model, m)

    @classmethod
    def load(cls, path: str | os.PathLike, **overrides) -> BCPolicy:
        """Load a checkpoint written by :meth:`save` (safely, ``weights_only=True``).

        :raises FileNotFoundError, ValueError: see :func:`agents.checkpoint.load_checkpoint`.
        """
        model, info = load_checkpoint(path)
        meta = info.get("meta", {}) or {}
        kw = dict(meta.get("policy", {}) or {})
        if "validity_model" in meta:
            try:
                kw["validity"] = ValidityModel.from_plain(meta["validity_model"])
            except (KeyError, TypeError, ValueError, RuntimeError) as exc:
                raise ValueError(f"{path}: incompatible validity model ({type(exc).__name__}: {exc})") from None
        kw.update(overrides)
        return cls(model, train_info=meta.get("train_info", {}), **kw)

    # ------------------------------------------------------------------------------- inference
    def probabilities(self, source, states: Sequence[int] = (0,), head: str | None = None) -> np.ndarray:
        """Step probabilities (len(states), N) for states of one assembly.

        :param source: an Assembly (any head), or its ``AssemblyGraph``/``AssemblyTensors``/env observation
            (``"expert"`` only: the validity model needs the part poses).
        :param head: ``"expert"``, ``"valid"`` or ``"min"`` (default: the policy's ``head``).
        """
        return self._step_function(source, head or self.head)[1]([int(s) for s in states])

    def _check_head(self, head: str) -> None:
        if head not in HEADS:
            raise ValueError(f"head={head!r} is not one of {HEADS}")
        if head != "expert" and self.validity is None:
            raise ValueError(f"head={head!r} needs a validity model (BCPolicy(..., validity=ValidityModel))")

    def _step_function(self, source, head: str, generator=None):
        """``(tensors, f, ev)``: the assembly's tensors, ``f(states) -> (len(states), N)`` step probabilities
        of ``head``, and the network evaluator (for its call count; None when the network is not used)."""
        self._check_head(head)
        if head != "expert" and not isinstance(source, Assembly):
            raise ValueError(f"head={head!r} needs the Assembly (the validity model reads the part poses), "
                             f"got a {type(source).__name__}; pass the Assembly or use head='expert'")
        tensors = AssemblyTensors.coerce(source)
        if head == "valid":
            def f(states):
                return self.validity.valid_probabilities(source, states)
            return tensors, f, None
        ev = _Evaluator(self.model, tensors, generator)
        if head == "expert":
            return tensors, ev, ev

        def g(states):
            return np.minimum(ev(states), self.validity.valid_probabilities(source, states))
        return tensors, g, ev

    def plan(
        self,
        assembly,
        threshold: float | None = None,
        max_sequences: int | None = 1000,
        time_budget: float | None = None,
        score: str = "min",
        validate=None,
        batch_states: int = 128,
        max_states: int | None = None,
        seed: int = 0,
        dive_states: int = 4,
        fallback_thresholds: Sequence[float] = (),
    ) -> PlanResult:
        """Complete sequences of Algorithm 1, ranked by sequence score (best first).

        :param assembly: an :class:`~asp_gym.assembly.Assembly` (or its ``AssemblyGraph``, an
            ``AssemblyTensors`` or an env observation).
        :param threshold: follow parts whose probability is ``>= threshold`` (lambda; default: the policy's).
        :param max_sequences: return at most this many (the top ones); None for all.
        :param time_budget: wall-time limit [s]; the search stops expanding when it is spent and returns
            the best sequences among the explored states (at least the first one found, if any).
        :param score: ``"min"`` (thesis) or ``"product"`` of the step probabilities.
        :param validate: optional :class:`~asp_gym.core.ValidityTable`: prune invalid actions.
        :param batch_states: states per forward pass.
        :param dive_states: states per forward pass until the first complete sequence is reached (small, so
            that a first plan exists early when a time budget cuts the search).
        :param max_states: optional cap on evaluated states.
        :param seed: seed of stochastic features (random encodings / permutation ablations only).
        :param fallback_thresholds: lower thresholds to retry with, in order, while no complete sequence
            was found (not in the thesis, whose planner returns nothing then). The network evaluations of
            the first search are reused.
        """
        t0 = time.perf_counter()
        gen = torch.Generator().manual_seed(seed) if self.config.features.stochastic else None
        tensors, step, ev = self._step_function(assembly, self.head, gen)
        cache: dict[int, np.ndarray] = {}

        def evaluate(states: list[int]) -> np.ndarray:
            todo = [s for s in states if s not in cache]
            if todo:
                for s, p in zip(todo, step(todo), strict=True):
                    cache[s] = p
            return np.stack([cache[s] for s in states])

        lams = [self.threshold if threshold is None else float(threshold), *[float(x) for x in fallback_thresholds]]
        calls = 0
        for lam in lams:
            budget = None if time_budget is None else max(0.0, float(time_budget) - (time.perf_counter() - t0))
            res = search_sequences(
                evaluate, tensors.num_parts, threshold=lam, max_sequences=max_sequences, time_budget=budget,
                score=score, validate=validate, batch_states=batch_states, max_states=max_states,
                dive_states=dive_states)
            calls = ev.calls if ev is not None else 0
            if len(res) or res.stopped_by == "time_budget":
                break
        res.forward_passes = calls
        res.states_evaluated = len(cache)
        res.elapsed_s = time.perf_counter() - t0
        return res

    # ------------------------------------------------------------------------------- policy protocol
    def reset(self, seed: int | None = None) -> None:
        """Forget the current episode's plan."""
        self._episode_plan = None

    def act(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any] | None = None) -> int:
        """The part to place next in the env observation ``obs`` (see ``mode``).

        A policy with a validity model (``head`` other than ``"expert"``) reads the part poses from
        ``info["assembly"]`` (``AssemblySeq-v0`` provides it).
        """
        tensors = AssemblyTensors.from_obs(obs)
        source = tensors
        if self.head != "expert":
            source = (info or {}).get("assembly")
            if not isinstance(source, Assembly):
                raise ValueError(f"BCPolicy.act with head={self.head!r} needs info['assembly'] (the part poses); "
                                 "AssemblySeq-v0 puts it there")
        n = tensors.num_parts
        flags = np.rint(np.asarray(obs["part_features"], dtype=np.float32)[:n, 0]).astype(np.int64)
        state = int(sum(int(f) << i for i, f in enumerate(flags)))
        mask = np.ones(n, dtype=bool) & (flags == 0)
        if self.use_action_mask and info is not None and "action_mask" in info:
            mask &= np.asarray(info["action_mask"][:n]).astype(bool)
        if self.mode == "plan":
            if state == 0 or self._episode_plan is None:
                opts = {"max_sequences": 1, **self.plan_options}
                plans = self.plan(source, **opts)
                self._episode_plan = plans[0].sequence if plans else None
            seq = self._episode_plan
            if seq is not None:
                k = state.bit_count()
                prefix = sum(1 << a for a in seq[:k])
                if prefix == state and k < n and mask[seq[k]]:
                    return int(seq[k])
        p = self.probabilities(source, [state])[0]
        if not mask.any():
            mask = flags == 0
        if not mask.any():
            return 0
        p = np.where(mask, p, -math.inf)
        return int(np.argmax(p))


def search_sequences(
    evaluate,
    num_parts: int,
    *,
    threshold: float = 0.5,
    max_sequences: int | None = 1000,
    time_budget: float | None = None,
    score: str = "min",
    validate=None,
    batch_states: int = 128,
    max_states: int | None = None,
    dive_states: int = 4,
) -> PlanResult:
    """Algorithm 1 over any step-probability function (the core of :meth:`BCPolicy.plan`).

    :param evaluate: ``evaluate(states: list[int]) -> array (len(states), num_parts)`` of probabilities.
    :param num_parts: N.
    :param threshold, max_sequences, time_budget, score, validate, batch_states, max_states, dive_states:
        see :meth:`BCPolicy.plan`.
    """
    t0 = time.perf_counter()
    deadline = None if time_budget is None else t0 + float(time_budget)
    if score not in SCORE_FUNCTIONS:
        raise ValueError(f"score={score!r} is not one of {SCORE_FUNCTIONS}")
    if batch_states < 1:
        raise ValueError(f"batch_states={batch_states} must be >= 1")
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


def _plain(obj):
    """Plain-data copy (for ``weights_only`` checkpoints): numpy scalars -> Python, tuples -> lists."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    return str(obj)
