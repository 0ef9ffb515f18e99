"""The part inputs that depend on the state, for states given as bitmasks: each part's assembled-flag and, on
the 3D level (``frames3d``), its ``[stable, held]`` flags; :func:`part_inputs` puts them beside an assembly's
static part inputs (:meth:`agents.assembly_tensors.AssemblyTensors.part_x_static`).

Used for one graph (:func:`agents.graph_data.assembly_to_heterodata`), for dense batches
(:func:`agents.graph_data.collate`) and for the step scorers' batches of successor states.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import torch
from torch import Tensor

from agents.features import FeatureConfig

if TYPE_CHECKING:
    from agents.assembly_tensors import AssemblyTensors

__all__ = ["state_flags", "state_status", "part_inputs"]


def part_inputs(assemblies: Sequence[AssemblyTensors], graph_index: Tensor, states: Tensor, pstatic: Tensor,
                cfg: FeatureConfig) -> Tensor:
    """(B, Np, F_p) part inputs ``[assembled-flag, static inputs(, stable, held)]`` of states of assemblies.

    :param graph_index: (B,) the assembly of each state; :param states: (B,) bitmask states.
    :param pstatic: (B, Np, F_p - 1 - status) the static part inputs of each state's assembly (padding zero).
    """
    np_ = pstatic.shape[1]
    pmask = torch.zeros(len(assemblies), np_, dtype=torch.bool)
    for k, a in enumerate(assemblies):
        pmask[k, :a.num_parts] = True
    pmask = pmask[graph_index]
    cols = [(state_flags(states, np_) * pmask).unsqueeze(-1), pstatic]
    if cfg.status_dim:
        cols.append(state_status(assemblies, graph_index, states, np_) * pmask.unsqueeze(-1))
    return torch.cat(cols, dim=-1)


def state_flags(states: Tensor, num_parts: int) -> Tensor:
    """(B, num_parts) float32 assembled-flags of int64 bitmask states (B,)."""
    bits = torch.arange(num_parts, dtype=torch.long)
    return ((states.reshape(-1, 1) >> bits) & 1).float()


def state_status(assemblies: Sequence, graph_index: Tensor, states: Tensor, num_parts: int) -> Tensor:
    """(B, num_parts, 2) float32 ``[stable, held]`` of every part in each state (0 for unplaced parts): a placed
    part is held when its cluster is held (:meth:`asp_gym.stability.StabilityFacts.held_parts`), else stable.

    :param assemblies: the batch's :class:`~agents.graph_data.AssemblyTensors` (3D: with ``stability``).
    :param graph_index: (B,) the assembly of each state; :param states: (B,) bitmask states.
    """
    gi = [int(g) for g in graph_index.reshape(-1).tolist()]
    st = [int(s) for s in states.reshape(-1).tolist()]
    held = [assemblies[g].stability.held_parts(s) if s else 0 for g, s in zip(gi, st, strict=True)]
    held_t = torch.as_tensor(held, dtype=torch.long)
    st_t = torch.as_tensor(st, dtype=torch.long)
    return torch.stack([state_flags(st_t & ~held_t, num_parts), state_flags(held_t, num_parts)], dim=-1)
