"""What the feasibility scorers read of an assembly: the network's pooled latent, or the learned validity
model's predictions summarised per assembly."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from agents.graph_data import AssemblyTensors, collate
from agents.model import GraphAssemblyNetwork, pooled_latent
from agents.validity_model import ValidityModel
from asp_gym.assembly import Assembly

__all__ = ["latent_vectors", "best_sequence_score", "validity_summary", "assembly_vectors", "VALIDITY_SUMMARY_NAMES"]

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
    model.eval()
    out = []
    feats = model.config.features
    for i in range(0, len(assemblies), batch_size):
        chunk = [AssemblyTensors.from_assembly(a, robot) for a in assemblies[i:i + batch_size]]
        b = collate(chunk, list(range(len(chunk))), [0] * len(chunk), features=feats)
        out.append(pooled_latent(model, b).double().numpy())
    return np.concatenate(out) if out else np.zeros((0, model.config.hidden_channels))


def best_sequence_score(validity: ValidityModel, assembly: Assembly) -> float:
    """The best sequence score (thesis Eq. 4.12: the minimum step probability) over every complete order,
    with the learned validity model's ``p_valid`` as the step probability. Near 1 when the model finds an
    order it is sure of, near 0 when every order has a step it thinks invalid.

    It is the score of the top plan of the planner's search (:func:`agents.search.search_sequences`) at
    threshold 0, computed here by dynamic programming over all ``2^N`` states at once (one batched
    evaluation of the validity model; a test checks the two agree):
    ``best(full) = 1``, ``best(s) = max over unplaced a of min(p_valid(a | s), best(s + a))``.
    """
    return _best_and_step_probabilities(validity, assembly)[0]


def _best_and_step_probabilities(validity: ValidityModel, assembly: Assembly) -> tuple[float, np.ndarray]:
    """:func:`best_sequence_score` and the step probabilities (2^N, N) of every state it evaluated."""
    n = assembly.num_parts
    states = np.arange(1 << n, dtype=np.int64)
    p = validity.valid_probabilities(assembly, states)  # (2^N, N), 0 for placed parts
    best = np.zeros(1 << n, dtype=np.float64)
    best[-1] = 1.0
    popcount = np.array([int(s).bit_count() for s in states]) if n else np.zeros(1, int)
    bits = np.int64(1) << np.arange(n, dtype=np.int64)
    for k in range(n - 1, -1, -1):
        idx = states[popcount == k]
        succ = idx[:, None] | bits[None, :]
        placed = (idx[:, None] & bits[None, :]) != 0
        cand = np.where(placed, 0.0, np.minimum(p[idx], best[succ]))
        best[idx] = cand.max(axis=1)
    return float(best[0]), p


def _loglog(p) -> np.ndarray:
    p = np.clip(np.asarray(p, dtype=np.float64), 1e-12, 1.0 - 1e-12)
    return np.log(-np.log(p))


def validity_summary(validity: ValidityModel, assembly: Assembly) -> np.ndarray:
    """What the learned validity model predicts about an assembly, as a vector a density model can fit
    (:data:`VALIDITY_SUMMARY_NAMES`): the best sequence score (:func:`best_sequence_score`), the best
    first placement ``max_a p_valid(a | {})``, the reachability ``max_k p_reach[a, k]`` of the least
    reachable part, and the mean reachability over parts. Each probability ``p`` enters as
    ``log(-log p)``, which spreads out the values near 1 that feasible assemblies have."""
    pr, _, _, _ = validity.facts(assembly)
    reach = pr.max(axis=1)
    best, p = _best_and_step_probabilities(validity, assembly)
    ps = [best, float(p[0].max()), float(reach.min()), float(reach.mean())]
    return _loglog(ps)


def assembly_vectors(input: str, assemblies: Sequence[Assembly], *, network: GraphAssemblyNetwork | None = None,
                     validity: ValidityModel | None = None, robot=None) -> np.ndarray:
    """The vectors (N, F) of one of :data:`~agents.feasibility.config.FLOW_INPUTS`: ``"latent"``
    (:func:`latent_vectors` of ``network``) or ``"validity"`` (:func:`validity_summary` of ``validity``)."""
    if input == "latent":
        return latent_vectors(network, list(assemblies), robot)
    if not len(assemblies):
        return np.zeros((0, len(VALIDITY_SUMMARY_NAMES)))
    return np.stack([validity_summary(validity, a) for a in assemblies])
