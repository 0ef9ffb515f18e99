"""What the feasibility scorers read of an assembly: the network's pooled latent, or the learned validity
model's predictions summarised per assembly."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import torch

from agents.feasibility.best_sequence import SEARCH_MAX_STATES, BestSequence, exact_or_searched
from agents.validity_model import ValidityModel
from asp_gym.assembly import Assembly

if TYPE_CHECKING:
    from agents.model import GraphAssemblyNetwork

__all__ = ["latent_vectors", "best_sequence_score", "best_validity_sequence", "validity_summary", "assembly_vectors",
           "VALIDITY_SUMMARY_NAMES"]

VALIDITY_SUMMARY_NAMES = ("best_sequence", "best_first_part", "least_reachable_part", "mean_part_reach")
"""The entries of :func:`validity_summary`, each ``log(-log p)`` of a probability ``p``."""


@torch.inference_mode()
def latent_vectors(model: GraphAssemblyNetwork, assemblies: Sequence[Assembly], robot=None,
                   batch_size: int = 256) -> np.ndarray:
    """The thesis's graph-level latent (Sec. 4.5.1): the channel-wise mean of the part embeddings of the
    initial-state graph, (len(assemblies), hidden_channels) float64.

    :param model: a trained Graph Assembly Network (put in eval mode).
    :param assemblies: the assemblies.
    :param robot: the robot whose base frame the workspace features use (the policy's robot).
    :param batch_size: graphs per forward pass.
    """
    from agents.graph_data import AssemblyTensors, collate  # on use: PyG takes seconds to import
    from agents.model import pooled_latent

    model.eval()
    out = []
    feats = model.config.features
    for i in range(0, len(assemblies), batch_size):
        chunk = [AssemblyTensors.from_assembly(a, robot) for a in assemblies[i:i + batch_size]]
        b = collate(chunk, list(range(len(chunk))), [0] * len(chunk), features=feats)
        out.append(pooled_latent(model, b).double().numpy())
    return np.concatenate(out) if out else np.zeros((0, model.config.hidden_channels))


def best_validity_sequence(validity: ValidityModel, assembly: Assembly, *,
                           max_states: int = SEARCH_MAX_STATES) -> BestSequence:
    """The best sequence of the learned validity model (thesis Eq. 4.12 with ``p_valid`` as the step
    probability): exact by dynamic programming up to :data:`~agents.feasibility.best_sequence.EXACT_MAX_PARTS`
    parts, else the planner's search under the ``max_states`` budget
    (:func:`~agents.feasibility.best_sequence.best_sequence`; a lower bound when the budget cuts it).

    :param validity: the learned validity model.
    :param assembly: the assembly.
    :param max_states: the search's budget of expanded states (assemblies above ``EXACT_MAX_PARTS`` parts).
    """
    return exact_or_searched(lambda states: validity.valid_probabilities(assembly, states), assembly.num_parts,
                             max_states=max_states)


def best_sequence_score(validity: ValidityModel, assembly: Assembly, *, max_states: int = SEARCH_MAX_STATES) -> float:
    """The best sequence score (thesis Eq. 4.12: the minimum step probability) over every complete order,
    with the learned validity model's ``p_valid`` as the step probability. Near 1 when the model finds an
    order it is sure of, near 0 when every order has a step it thinks invalid.

    It is the score of the top plan of the planner's search (:func:`agents.search.search_sequences`) at
    threshold 0 (a test checks the two agree). Above
    :data:`~agents.feasibility.best_sequence.EXACT_MAX_PARTS` parts, when ``max_states`` cuts the search,
    it is a lower bound: the score of the best complete order found (:func:`best_validity_sequence`).

    :param validity: the learned validity model.
    :param assembly: the assembly.
    :param max_states: the search's budget of expanded states.
    """
    return best_validity_sequence(validity, assembly, max_states=max_states).score


def _loglog(p) -> np.ndarray:
    p = np.clip(np.asarray(p, dtype=np.float64), 1e-12, 1.0 - 1e-12)
    return np.log(-np.log(p))


def validity_summary(validity: ValidityModel, assembly: Assembly, *,
                     max_states: int = SEARCH_MAX_STATES) -> np.ndarray:
    """What the learned validity model predicts about an assembly, as a vector a density model can fit
    (:data:`VALIDITY_SUMMARY_NAMES`): the best sequence score (:func:`best_sequence_score`), the best
    first placement ``max_a p_valid(a | {})``, the reachability ``max_k p_reach[a, k]`` of the least
    reachable part, and the mean reachability over parts. Each probability ``p`` enters as
    ``log(-log p)``, which spreads out the values near 1 that feasible assemblies have.

    :param validity: the learned validity model.
    :param assembly: the assembly.
    :param max_states: the budget of the best sequence score's search (:func:`best_sequence_score`).
    """
    pr = validity.facts(assembly)[0]  # p_reach (N, K): the first fact of the flat and the 3D model
    reach = pr.max(axis=1)
    best = best_sequence_score(validity, assembly, max_states=max_states)
    first = float(validity.valid_probabilities(assembly, [0])[0].max()) if assembly.num_parts else 1.0
    ps = [best, first, float(reach.min()), float(reach.mean())]
    return _loglog(ps)


def assembly_vectors(kind: str, assemblies: Sequence[Assembly], *, network: GraphAssemblyNetwork | None = None,
                     validity: ValidityModel | None = None, robot=None,
                     max_states: int = SEARCH_MAX_STATES) -> np.ndarray:
    """The vectors (N, F) of one of :data:`~agents.feasibility.config.VECTOR_KINDS`: ``"latent"``
    (:func:`latent_vectors` of ``network``) or ``"validity"`` (:func:`validity_summary` of ``validity``).

    :param kind: ``"latent"`` or ``"validity"`` (``FeasibilityConfig.vectors``).
    :param assemblies: the assemblies.
    :param network: the Graph Assembly Network (``"latent"``).
    :param validity: the learned validity model (``"validity"``).
    :param robot: the robot whose base frame the latent's workspace features use.
    :param max_states: the budget of the best sequence score's search (``"validity"``).
    """
    if kind == "latent":
        return latent_vectors(network, list(assemblies), robot)
    if not len(assemblies):
        return np.zeros((0, len(VALIDITY_SUMMARY_NAMES)))
    return np.stack([validity_summary(validity, a, max_states=max_states) for a in assemblies])
