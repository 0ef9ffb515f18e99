"""What a fitted feasibility scorer computes for a list of assemblies, one value per method, chosen once when
the scorer is built (:meth:`agents.feasibility.scorer.FeasibilityScorer.scores` calls it):

* :class:`VectorScore` (``"flow"``, ``"ocsvm"``): a fitted model's decision on the per-assembly vectors;
* :class:`BestSequenceScore` (``"validity"``, ``"set_size"``): the best sequence score (thesis Eq. 4.12, the
  minimum step probability along the best complete order) of a step scorer's probabilities, exact by dynamic
  programming up to ``exact_max_parts`` parts, else the planner's search under a budget of states;
* :class:`JointScore` (``"joint"``): the smaller of the set-size and flow scores, each standardised by
  :func:`joint_scale`;
* :class:`FinalStabilityScore` (``set_size.final_stability``, ``"frames3d"``): another score, set to a floor
  for an assembly whose finished frame does not stand by itself.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from agents.feasibility.best_sequence import exact_or_searched
from agents.step_scores import StepScorer
from asp_gym.assembly import Assembly

__all__ = ["ScoreFunction", "VectorScore", "BestSequenceScore", "FinalStabilityScore", "JointScore", "joint_scale"]

ScoreFunction = Callable[[Sequence[Assembly]], np.ndarray]
"""``f(assemblies) -> (N,) float64`` scores, higher = more likely feasible."""


class VectorScore:
    """A fitted model's decision on per-assembly vectors (flow log-likelihood, one-class SVM decision).

    :param vectors: ``vectors(assemblies) -> (N, F)``, the inputs the model was fitted on.
    :param decide: ``decide(x) -> (N,)`` the model's score of each vector.
    """

    def __init__(self, vectors: Callable[[Sequence[Assembly]], np.ndarray],
                 decide: Callable[[np.ndarray], np.ndarray]) -> None:
        self.vectors, self.decide = vectors, decide

    def __call__(self, assemblies: Sequence[Assembly]) -> np.ndarray:
        return np.asarray(self.decide(self.vectors(assemblies)), dtype=np.float64)


class BestSequenceScore:
    """The best sequence score of a step scorer, per assembly.

    :param scorer: the :class:`~agents.step_scores.StepScorer` whose probabilities are the step probabilities
        (the learned validity model's, or the Graph Assembly Network's).
    :param max_states: the search's budget of expanded states (a lower bound when it cuts the search).
    :param exact_max_parts: assemblies of at most this many parts are scored exactly over all ``2**N``
        states (0: always by the budgeted search, for scorers whose every state costs a forward pass).
    """

    def __init__(self, scorer: StepScorer, *, max_states: int, exact_max_parts: int = 0) -> None:
        self.scorer, self.max_states, self.exact_max_parts = scorer, int(max_states), int(exact_max_parts)

    def one(self, assembly: Assembly) -> float:
        """The best sequence score of one assembly."""
        return exact_or_searched(self.scorer.for_assembly(assembly), assembly.num_parts,
                                 max_states=self.max_states, exact_max_parts=self.exact_max_parts).score

    def __call__(self, assemblies: Sequence[Assembly]) -> np.ndarray:
        return np.array([self.one(a) for a in assemblies], dtype=np.float64)


class FinalStabilityScore:
    """``inner``'s scores, with 0 for every 3D assembly whose finished frame does not stand by itself: some
    cluster of the full state is held under the level's analytic stability rule
    (:meth:`asp_gym.stability.StabilityFacts.num_held`; from the part poses, no simulator).

    :param inner: the score function whose values are kept for the frames that stand.
    :param floor: the score of a frame that does not stand (at most every score of ``inner``).
    """

    def __init__(self, inner: ScoreFunction, floor: float = 0.0) -> None:
        self.inner, self.floor = inner, float(floor)

    def __call__(self, assemblies: Sequence[Assembly]) -> np.ndarray:
        from asp_gym.stability import stability_facts

        s = np.asarray(self.inner(assemblies), dtype=np.float64)
        stands = np.array([stability_facts(a).num_held((1 << a.num_parts) - 1) == 0 for a in assemblies], dtype=bool)
        return np.where(stands, s, self.floor)


_LOGIT_CLIP = 1e-6  # best sequence scores are clipped to [1e-6, 1 - 1e-6] before the logit


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(np.asarray(p, dtype=np.float64), _LOGIT_CLIP, 1.0 - _LOGIT_CLIP)
    return np.log(p / (1.0 - p))


def joint_scale(set_size: ScoreFunction, flow: ScoreFunction, assemblies: Sequence[Assembly]) -> dict[str, list[float]]:
    """``{"set_size": [median, iqr], "flow": [median, iqr]}`` of the two scores (the best sequence score as
    a logit) over ``assemblies`` (the feasible training records; an IQR of 0 is taken as 1).

    :param set_size: the best sequence score function (without the final-stability floor).
    :param flow: the flow's log-likelihood score function.
    :param assemblies: the feasible assemblies the scale is read from.
    """
    out = {}
    for name, values in (("set_size", _logit(set_size(assemblies))), ("flow", np.asarray(flow(assemblies)))):
        q25, q50, q75 = np.percentile(values, [25, 50, 75])
        out[name] = [float(q50), float(q75 - q25) or 1.0]
    return out


class JointScore:
    """The smaller of two standardised scores, ``min((logit(b) - m_b) / r_b, (f - m_f) / r_f)``: ``b`` the
    best sequence score, ``f`` the flow's log-likelihood, ``m`` and ``r`` their median and interquartile
    range on the feasible training records (:func:`joint_scale`).

    :param set_size: the best sequence score function.
    :param flow: the flow's log-likelihood score function.
    :param scale: what :func:`joint_scale` returned.
    """

    def __init__(self, set_size: ScoreFunction, flow: ScoreFunction, scale: dict[str, list[float]]) -> None:
        self.set_size, self.flow, self.scale = set_size, flow, scale

    def __call__(self, assemblies: Sequence[Assembly]) -> np.ndarray:
        (mb, rb), (mf, rf) = self.scale["set_size"], self.scale["flow"]
        b = (_logit(self.set_size(assemblies)) - mb) / rb
        f = (np.asarray(self.flow(assemblies), dtype=np.float64) - mf) / rf
        return np.minimum(b, f)
