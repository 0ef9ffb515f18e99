"""SB3's padded ``Dict`` observations as the graph network's :class:`~agents.graph_data.DenseBatch`
(:func:`dense_batch_from_obs`), one graph per distinct assembly.

Observations are grouped by the exact bytes of their assembly-dependent arrays (:func:`assembly_groups`:
:data:`STATIC_KEYS` and ``part_features`` without its flag column), and the surface and surface-pair inputs
(the bulk of an observation: ``(M, M)`` arrays) are converted once per assembly; only the part inputs are
converted per state. The graphs are ordered as a fixed random projection of their inputs orders them (the order
of the code before issue 23, which grouped by that projection), so that the dropout draws of a training pass
fall on the same assemblies.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from agents.features import AXIS_DIM_3D, FeatureConfig
from agents.graph_data import DenseBatch

__all__ = ["dense_batch_from_obs", "dense_batch_and_keys", "assembly_groups", "part_inputs", "graphs_of",
           "surface_slots", "STATIC_KEYS"]

STATIC_KEYS = ("part_mask", "surface_mask", "surface_features", "surface_part", "surface_relation",
               "surface_workspace", "surface_contact", "part_workspace", "surface_relation_axis", "part_pose",
               "part_on_table")
"""Observation keys that depend on the assembly only (``part_features`` too, except its flag column; the 3D
level's ``part_status`` depends on the state)."""


def dense_batch_from_obs(obs: dict[str, Tensor], features: FeatureConfig, pe: Tensor,
                         share_assemblies: bool = True) -> DenseBatch:
    """A :class:`DenseBatch` of a batch of padded observations, one graph per distinct assembly.

    The node inputs are those of :func:`agents.graph_data.collate` for the same assemblies and states:
    ``[flag, part-type, PE(part-id)(, workspace)]`` per part, ``[surface-type, PE(surface-id)(, normal,
    face centre)]`` per surface and ``[relation(, contact)]`` per surface pair, lengths in the units of
    ``features`` (the observation's metres divided by ``FeatureConfig.relation_unit_m`` and siblings).
    Observations whose state-independent inputs are equal, byte for byte (states of one assembly), share one
    graph, so the network's state-independent layers run once for them (as in BC training).

    :param obs: tensors of the observation keys (SB3 casts them to float32; the casts are undone here).
    :param features: the network's :class:`FeatureConfig` (deterministic encodings only).
    :param pe: (at least M, id_dim) id encodings of ids 0, 1, ...
    :param share_assemblies: group observations by assembly (False: one graph per observation).
    """
    return dense_batch_and_keys(obs, features, pe, share_assemblies)[0]


def dense_batch_and_keys(obs: dict[str, Tensor], features: FeatureConfig, pe: Tensor, share_assemblies: bool = True
                         ) -> tuple[DenseBatch, Tensor, list[bytes] | None]:
    """``(batch, first, keys)``: :func:`dense_batch_from_obs`, an observation index per graph (G,) and, when
    ``share_assemblies``, each graph's assembly key (:func:`assembly_groups`; None otherwise)."""
    x_part, pmask, m = part_inputs(obs, features, pe)
    b = x_part.shape[0]
    everyone = torch.arange(b)
    if not share_assemblies or b == 0:
        return _batch(obs, features, pe, everyone, everyone, x_part, pmask, m), everyone, None
    first, inverse, keys = assembly_groups(obs)
    if first.numel() == b:  # all differ: one graph per observation, in their order
        return _batch(obs, features, pe, everyone, everyone, x_part, pmask, m), everyone, keys
    batch = _batch(obs, features, pe, first, inverse, x_part, pmask, m)
    static_part = x_part[first][..., 1:x_part.shape[-1] - features.status_dim]  # the state's inputs left out
    order = _projection_order(torch.cat([batch.x_surface.flatten(1), batch.relation.flatten(1),
                                         batch.surface_part.float(), static_part.flatten(1)], dim=1))
    if order is None:  # two assemblies on one projection value (never observed): nothing is shared, as before
        return _batch(obs, features, pe, everyone, everyone, x_part, pmask, m), everyone, [keys[i] for i in inverse]
    rank = torch.empty_like(order)
    rank[order] = torch.arange(order.numel())
    batch = DenseBatch(x_surface=batch.x_surface[order], relation=batch.relation[order],
                       surface_mask=batch.surface_mask[order], surface_part=batch.surface_part[order],
                       graph_index=rank[inverse], x_part=x_part, part_mask=pmask)
    return batch, first[order], [keys[i] for i in order.tolist()]


def part_inputs(obs: dict[str, Tensor], features: FeatureConfig, pe: Tensor) -> tuple[Tensor, Tensor, int]:
    """``(x_part (B, n, F_p), part_mask (B, n), m)``: the part inputs of every observation, cut to the batch's
    largest part count ``n``, and its largest surface count ``m``."""
    pmask_full = obs["part_mask"] > 0.5
    b = pmask_full.shape[0]
    n = max(int(pmask_full.sum(1).max()), 1) if b else 1
    m = max(int((obs["surface_mask"] > 0.5).sum(1).max()), 1) if b else 1
    pmask = pmask_full[:, :n]
    return torch.cat(_part_columns(obs, features, pe, b, n), dim=-1) * pmask.unsqueeze(-1), pmask, m


def graphs_of(obs: dict[str, Tensor], features: FeatureConfig, pe: Tensor, first: Tensor, n: int, m: int
              ) -> DenseBatch:
    """The :class:`DenseBatch` of the assemblies of the observations ``first`` (G graphs at ``m`` surface and
    ``n`` part slots) and no states."""
    none = torch.zeros(0, dtype=torch.long)
    return _batch(obs, features, pe, first, none, obs["part_features"].new_zeros(0, n, 0),
                  torch.zeros(0, n, dtype=torch.bool), m)


def surface_slots(obs: dict[str, Tensor], first: Tensor, n: int, m: int) -> tuple[Tensor, Tensor]:
    """``(surface_mask (G, m), surface_part (G, m))`` of the assemblies of the observations ``first``, as in
    their :class:`DenseBatch`."""
    smask = obs["surface_mask"][first, :m] > 0.5
    return smask, torch.round(obs["surface_part"][first, :m]).long().clamp(0, n - 1) * smask


def assembly_groups(obs: dict[str, Tensor]) -> tuple[Tensor, Tensor, list[bytes]]:
    """``(first (G,), inverse (B,), keys)``: the observations grouped by the bytes of their assembly-dependent
    arrays (:data:`STATIC_KEYS` present, and ``part_features`` without its flag column); ``first[g]`` is the
    first observation of group ``g``, ``inverse[i]`` the group of observation ``i``, ``keys[g]`` the group's
    bytes (an exact key: equal bytes, equal arrays)."""
    b = obs["part_mask"].shape[0]
    arrays = [obs[k] for k in STATIC_KEYS if k in obs] + [obs["part_features"][..., 1:]]
    rows = np.concatenate([_bytes(a, b) for a in arrays], axis=1)
    index: dict[bytes, int] = {}
    inverse = [index.setdefault(row.tobytes(), len(index)) for row in rows]
    inv = torch.tensor(inverse, dtype=torch.long)
    first = torch.full((len(index),), b, dtype=torch.long).scatter_reduce(0, inv, torch.arange(b), reduce="amin")
    return first, inv, list(index)


def _bytes(a: Tensor, b: int) -> np.ndarray:
    """(B, bytes) the raw bytes of each row of ``a``."""
    return np.ascontiguousarray(a.detach().reshape(b, -1).numpy()).view(np.uint8)


def _projection_order(rows: Tensor) -> Tensor | None:
    """The order of ``rows`` by a fixed random projection (float64; the seed and weights of the grouping before
    issue 23), or None when two rows share a value."""
    gen = torch.Generator().manual_seed(0)
    w = torch.rand(rows.shape[1], generator=gen, dtype=torch.float64) + 0.5
    key = rows.detach().double() @ w
    uniq = torch.unique(key)
    if uniq.numel() != rows.shape[0]:
        return None
    return torch.argsort(key)


def _batch(obs: dict[str, Tensor], features: FeatureConfig, pe: Tensor, first: Tensor, gi: Tensor, x_part: Tensor,
           pmask: Tensor, m: int) -> DenseBatch:
    """The batch whose graphs are the assemblies of the observations ``first`` (state i on graph ``gi[i]``)."""
    smask, surface_part = surface_slots(obs, first, pmask.shape[1], m)
    x_surface = torch.cat(_surface_columns(obs, features, pe, first, m), dim=-1) * smask.unsqueeze(-1)
    rel = features.relation_input(obs["surface_relation"][first, :m, :m], surface_part).unsqueeze(-1)
    if features.frames3d:  # the one-hot axis of each parallel pair (x, y, z), as agents.graph_data
        axis = torch.round(obs["surface_relation_axis"][first, :m, :m]).long().clamp(0, AXIS_DIM_3D)
        rel = torch.cat([rel, torch.nn.functional.one_hot(axis, AXIS_DIM_3D + 1)[..., 1:].float()], dim=-1)
    if features.contact:
        rel = torch.cat([rel, features.contact_input(obs["surface_contact"][first, :m, :m])], dim=-1)
    return DenseBatch(x_surface=x_surface, relation=rel, surface_mask=smask, surface_part=surface_part,
                      graph_index=gi, x_part=x_part, part_mask=pmask)


def _part_columns(obs: dict[str, Tensor], features: FeatureConfig, pe: Tensor, b: int, n: int) -> list[Tensor]:
    """The part input columns (before the mask), in :func:`agents.graph_data.collate`'s order: ``[flag, type,
    PE(id)(, workspace)]`` (3D level: then ``on_table``, ``stable``, ``held``)."""
    cols = [torch.round(obs["part_features"][:, :n, 0:2]), pe[:n].expand(b, n, pe.shape[1])]
    if features.workspace:
        ws = _pose_input_3d(obs["part_pose"][:, :n]) if features.frames3d else obs["part_workspace"][:, :n]
        cols.append(features.part_workspace_input(ws))
    if features.frames3d:
        cols += [torch.round(obs["part_on_table"][:, :n]).unsqueeze(-1), torch.round(obs["part_status"][:, :n])]
    return cols


def _surface_columns(obs: dict[str, Tensor], features: FeatureConfig, pe: Tensor, first: Tensor, m: int
                     ) -> list[Tensor]:
    """The surface input columns of the observations ``first`` (before the mask): ``[type, PE(id)(,
    workspace)]``."""
    g = first.numel()
    cols = [torch.round(obs["surface_features"][first, :m, 0:1]), pe[:m].expand(g, m, pe.shape[1])]
    if features.workspace:
        cols.append(features.surface_workspace_input(obs["surface_workspace"][first, :m]))
    return cols


def _pose_input_3d(pose: Tensor) -> Tensor:
    """(..., 13) ``[radius, x, y, z, rotation (9)]`` of ``AssemblySeq3D-v0``'s ``part_pose`` (..., 12): the radius
    computed in float64 from the float32 pose, as :func:`agents.graph_data3d.tensors_from_assembly3d` does."""
    radius = torch.hypot(pose[..., 0].double(), pose[..., 1].double()).float().unsqueeze(-1)
    return torch.cat([radius, pose], dim=-1)
