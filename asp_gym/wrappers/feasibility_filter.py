"""``FeasibilityFilter``: reject predicted-infeasible assemblies at reset, before the agent sees them."""

from __future__ import annotations

import copy
import math
import numbers
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["FeasibilityFilter", "REJECT_MODES"]

REJECT_MODES = ("resample", "terminate")

_STREAM = 0x46_46_4C_54  # "FFLT": keeps the wrapper's resampling stream apart from the inner env's


def _fresh(info: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``info`` whose mutable values (dicts, lists, arrays) are new objects; immutable values
    (the assembly, an explanation) are shared."""
    return {k: copy.deepcopy(v) if isinstance(v, (dict, list, np.ndarray)) else v for k, v in info.items()}


class FeasibilityFilter(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Scores each episode's assembly at reset and rejects the ones predicted infeasible.

    ## Description
    After the inner env's ``reset``, the episode's assembly (``info["assembly"]``, as
    ``AssemblySeq-v0`` reports it) is scored with ``scorer(assembly) -> float`` (higher = more likely
    feasible; any callable: ``asp_gym`` knows nothing of the learned scorers). An assembly scoring
    below ``threshold`` is *rejected*:

    * ``on_reject="resample"``: the inner env is reset again, with a seed drawn from the wrapper's own
      generator (seeded by ``reset(seed=...)``, so a seeded filter is deterministic), without
      ``options["assembly"]``, until an assembly passes or ``max_resamples`` resets were made;
    * ``on_reject="terminate"``: the episode ends at once (below).

    A *rejected episode* -- ``"terminate"`` mode, an assembly passed explicitly as
    ``options["assembly"]`` (never replaced: it is scored and reported), or ``"resample"`` mode when
    ``max_resamples`` resets all failed ("exhausted": the last draw is kept) -- starts normally: ``reset``
    returns the rejected assembly's observation with ``info["rejected"] = True``. Its first ``step``, whatever
    the action, returns ``terminated=True``, reward 0.0 and the same observation, and never reaches the
    inner env; ``action_masks()`` and ``info["action_mask"]`` are all ones (every action ends it the same
    way). So every episode that the agent can play scored at least ``threshold``, and a filter whose
    scorer rejects everything still returns from every reset after at most ``1 + max_resamples`` inner
    resets.

    ## Information
    Every ``reset`` and ``step`` info has, besides the inner env's keys: ``feasibility_score`` (float,
    the score of the episode's assembly), ``rejected`` (bool), ``resamples`` (inner resets this reset made
    to replace rejected draws), ``resamples_exhausted`` (bool) and, when the scorer has an
    ``explain(assembly)`` method, ``feasibility_explanation`` (its result for the episode's assembly,
    computed once per reset).

    If ``reset`` raises (the scorer or the inner env failed), the wrapper is left needing a new reset:
    ``step`` and ``action_masks`` raise :class:`gymnasium.error.ResetNeeded` until a reset completes, so they
    never mix the previous episode's state with the inner env's new one.

    ## Counters
    :attr:`episodes` (resets), :attr:`scored` (assemblies scored), :attr:`rejections` (scored
    assemblies below the threshold, each draw counted), :attr:`resamples` (inner resets that replaced a
    rejected draw), :attr:`rejected_episodes` and :attr:`exhausted` (episodes that ended rejected, and
    those of them that ran out of resamples); :meth:`stats` returns them as a dict.

    ## Arguments
    :param env: an ``AssemblySeq-v0`` env (possibly wrapped), or any env whose reset info has
        ``"assembly"``.
    :param scorer: ``scorer(assembly) -> float``, higher = more likely feasible; to pickle the filter,
        the scorer must pickle. A score that is not a real number (a string, a bool, None) or is NaN
        raises ValueError at reset, naming the scorer.
    :param threshold: assemblies scoring below it are rejected, a real number (None: ``scorer.threshold``;
        a scorer without one raises ValueError). Strings, bools and NaN are refused (ValueError).
    :param on_reject: ``"resample"`` or ``"terminate"``.
    :param max_resamples: most inner resets per reset to replace rejected draws (``"resample"`` mode).
    """

    def __init__(self, env: gym.Env, scorer: Callable[[Any], float], threshold: float | None = None,
                 on_reject: str = "resample", max_resamples: int = 100) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, scorer=scorer, threshold=threshold, on_reject=on_reject,
                                                 max_resamples=max_resamples)  # env.spec can rebuild the filter
        gym.Wrapper.__init__(self, env)
        if not callable(scorer):
            raise TypeError(f"FeasibilityFilter: scorer must be a callable assembly -> float, got "
                            f"{type(scorer).__name__}")
        if on_reject not in REJECT_MODES:
            raise ValueError(f"FeasibilityFilter: on_reject={on_reject!r} must be one of {REJECT_MODES}")
        if isinstance(max_resamples, bool) or not isinstance(max_resamples, (int, np.integer)) or max_resamples < 0:
            raise ValueError(f"FeasibilityFilter: max_resamples={max_resamples!r} must be an integer >= 0")
        if threshold is None:
            threshold = getattr(scorer, "threshold", None)
            if threshold is None:
                raise ValueError(f"FeasibilityFilter: threshold=None, and the scorer ({type(scorer).__name__}) has "
                                 "no `threshold` attribute; pass threshold=... (assemblies scoring below it are "
                                 "rejected)")
        if not _is_real(threshold):
            raise ValueError(f"FeasibilityFilter: threshold={threshold!r} ({type(threshold).__name__}) must be a real "
                             "number, e.g. threshold=0.5")
        threshold = float(threshold)
        if math.isnan(threshold):
            raise ValueError("FeasibilityFilter: threshold is NaN; pass a number")
        self.scorer = scorer
        self.threshold = threshold
        self.on_reject = on_reject
        self.max_resamples = int(max_resamples)
        self._rng: np.random.Generator | None = None
        self.episodes = self.scored = self.rejections = self.resamples = 0
        self.rejected_episodes = self.exhausted = 0
        self._rejected = False
        self._rejected_obs: Any = None
        self._extra: dict[str, Any] = {}
        self._rejected_info: dict[str, Any] = {}
        self._needs_reset = False  # True while a reset that raised has not been followed by one that completed

    # ------------------------------------------------------------------ scoring
    def _score(self, info: dict[str, Any]) -> float:
        assembly = info.get("assembly")
        if assembly is None:
            raise ValueError("FeasibilityFilter: the inner env's reset info has no 'assembly' to score; wrap an "
                             "AssemblySeq-v0 env (or one that reports info['assembly'])")
        raw = self.scorer(assembly)
        if not _is_real(raw) or math.isnan(raw):
            got = "NaN" if _is_real(raw) else f"{raw!r} ({type(raw).__name__})"
            raise ValueError(f"FeasibilityFilter: the scorer {_name(self.scorer)} returned {got} for a "
                             f"{assembly.num_parts}-part assembly; it must return a real number (a float, not a "
                             "string, bool or NaN; higher = more likely feasible)")
        score = float(raw)
        self.scored += 1
        return score

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._rng = np.random.default_rng([int(seed), _STREAM])
        elif self._rng is None:
            self._rng = np.random.default_rng()
        self._needs_reset = True  # set back only when this reset completes
        self._rejected = False
        self._extra = {}
        explicit = options is not None and options.get("assembly") is not None
        obs, info = self.env.reset(seed=seed, options=options)
        self.episodes += 1
        score = self._score(info)
        resamples = 0
        if self.on_reject == "resample" and not explicit:
            redraw = {k: v for k, v in options.items() if k != "assembly"} if options else None
            while score < self.threshold and resamples < self.max_resamples:
                self.rejections += 1
                resamples += 1
                self.resamples += 1
                obs, info = self.env.reset(seed=int(self._rng.integers(2**63)), options=redraw)
                score = self._score(info)
        rejected = score < self.threshold
        exhausted = rejected and self.on_reject == "resample" and not explicit
        if rejected:
            self.rejections += 1
            self.rejected_episodes += 1
            self.exhausted += int(exhausted)
        self._extra = {"feasibility_score": score, "rejected": rejected, "resamples": resamples,
                       "resamples_exhausted": exhausted}
        explain = getattr(self.scorer, "explain", None)
        if callable(explain):
            self._extra["feasibility_explanation"] = explain(info["assembly"])
        self._rejected = rejected
        info = dict(info, **self._extra)
        if rejected:
            info["action_mask"] = self._all_ones()
            self._rejected_obs = copy.deepcopy(obs)
            self._rejected_info = _fresh(info)
        self._needs_reset = False
        return obs, info

    def _check_reset(self) -> None:
        if self._needs_reset:
            raise gym.error.ResetNeeded("FeasibilityFilter: the last reset() raised before it completed, so the "
                                        "episode is undefined; call reset() again")

    def step(self, action):
        self._check_reset()
        if self._rejected:
            return copy.deepcopy(self._rejected_obs), 0.0, True, False, _fresh(self._rejected_info)
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, dict(info, **self._extra)

    def action_masks(self) -> np.ndarray:
        """The inner env's action mask (np.int8), all ones during a rejected episode (for sb3-contrib's
        MaskablePPO, which reads it through ``get_wrapper_attr``)."""
        self._check_reset()
        if self._rejected:
            return self._all_ones()
        return np.asarray(self.env.get_wrapper_attr("action_masks")())

    def _all_ones(self) -> np.ndarray:
        return np.ones(int(self.action_space.n), dtype=np.int8)

    # ------------------------------------------------------------------ counters
    def stats(self) -> dict[str, float]:
        """The counters, and ``rejection_rate`` = rejections / scored (0 before the first reset)."""
        return {
            "episodes": self.episodes,
            "scored": self.scored,
            "rejections": self.rejections,
            "resamples": self.resamples,
            "rejected_episodes": self.rejected_episodes,
            "exhausted": self.exhausted,
            "rejection_rate": self.rejections / self.scored if self.scored else 0.0,
        }


def _is_real(x: Any) -> bool:
    """Whether ``x`` is a real number (Python or numpy), not a bool."""
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


def _name(scorer: Any) -> str:
    """A short name of a scorer for messages: a function's qualified name, else its repr when short, else its
    type."""
    name = getattr(scorer, "__qualname__", None)
    if isinstance(name, str):
        return name
    text = repr(scorer)
    return text if len(text) <= 80 and "\n" not in text else type(scorer).__name__
