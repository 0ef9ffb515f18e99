"""What a fitted feasibility scorer computes for a list of assemblies, one value per method, chosen once when
the scorer is built (:meth:`agents.feasibility.scorer.FeasibilityScorer.scores` calls it):

* :class:`VectorScore` (``"flow"``, ``"ocsvm"``): a fitted model's decision on the per-assembly vectors;
* :class:`BestSequenceScore` (``"validity"``, ``"set_size"``): the best sequence score (thesis Eq. 4.12, the
  minimum step probability along the best complete order) of a step scorer's probabilities, exact by dynamic
  programming up to ``exact_max_parts`` parts, else the planner's search under a budget of states;
* :class:`FinalStabilityScore` (``set_size.final_stability``, ``"frames3d"``): another score, set to 0 for an
  assembly whose finished frame does not stand by itself.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from agents.feasibility.best_sequence import exact_or_searched
from agents.step_scores import StepScorer
from asp_gym.assembly import Assembly

__all__ = ["ScoreFunction", "VectorScore", "BestSequenceScore", "FinalStabilityScore"]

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

    :param inner: the score function whose values are kept for the frames that stand (scores >= 0).
    """

    def __init__(self, inner: ScoreFunction) -> None:
        self.inner = inner

    def __call__(self, assemblies: Sequence[Assembly]) -> np.ndarray:
        from asp_gym.stability import stability_facts

        s = np.asarray(self.inner(assemblies), dtype=np.float64)
        stands = np.array([stability_facts(a).num_held((1 << a.num_parts) - 1) == 0 for a in assemblies], dtype=bool)
        return np.where(stands, s, 0.0)
