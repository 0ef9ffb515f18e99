"""The observation -> dense batch conversion of the RL graph extractor as it was before issue 23's speed-up (the
reference the fast :mod:`agents.rl.obs_batch` is tested against): every observation converted in full, then
grouped by a random projection of the converted rows, checked exactly."""

from __future__ import annotations

import torch
from torch import Tensor

from agents.features import AXIS_DIM_3D, FeatureConfig
from agents.graph_data import DenseBatch

__all__ = ["reference_dense_batch"]


def reference_dense_batch(obs: dict[str, Tensor], features: FeatureConfig, pe: Tensor,
                          share_assemblies: bool = True) -> tuple[DenseBatch, Tensor]:
    """``(batch, first)`` as the extractor built them before issue 23."""
    return _dense_batch(obs, features, pe, share_assemblies)


def _dense_batch(obs: dict[str, Tensor], features: FeatureConfig, pe: Tensor,
                 share_assemblies: bool) -> tuple[DenseBatch, Tensor]:
    """``(batch, first)``: :func:`dense_batch_from_obs` and one observation index per assembly (G,)."""
    pmask_full = obs["part_mask"] > 0.5
    smask_full = obs["surface_mask"] > 0.5
    b = pmask_full.shape[0]
    n = max(int(pmask_full.sum(1).max()), 1) if b else 1
    m = max(int(smask_full.sum(1).max()), 1) if b else 1
    pmask, smask = pmask_full[:, :n], smask_full[:, :m]
    pcols, scols = _node_columns(obs, features, pe, b, n, m)
    x_part = torch.cat(pcols, dim=-1) * pmask.unsqueeze(-1)
    x_surface = torch.cat(scols, dim=-1) * smask.unsqueeze(-1)
    surface_part = torch.round(obs["surface_part"][:, :m]).long().clamp(0, n - 1) * smask
    rel = features.relation_input(obs["surface_relation"][:, :m, :m], surface_part).unsqueeze(-1)
    if features.frames3d:  # the one-hot axis of each parallel pair (x, y, z), as agents.graph_data
        axis = torch.round(obs["surface_relation_axis"][:, :m, :m]).long().clamp(0, AXIS_DIM_3D)
        rel = torch.cat([rel, torch.nn.functional.one_hot(axis, AXIS_DIM_3D + 1)[..., 1:].float()], dim=-1)
    if features.contact:
        rel = torch.cat([rel, features.contact_input(obs["surface_contact"][:, :m, :m])], dim=-1)
    gi = first = torch.arange(b)
    if share_assemblies and b > 1:
        static_part = x_part[..., 1:x_part.shape[-1] - features.status_dim]  # the state's inputs left out
        shared, inv = _group_equal_rows(torch.cat([x_surface.flatten(1), rel.flatten(1), surface_part.float(),
                                                   static_part.flatten(1)], dim=1))
        if shared is not None:
            x_surface, rel, smask, surface_part, gi, first = (x_surface[shared], rel[shared], smask[shared],
                                                              surface_part[shared], inv, shared)
    batch = DenseBatch(x_surface=x_surface, relation=rel, surface_mask=smask, surface_part=surface_part,
                       graph_index=gi, x_part=x_part, part_mask=pmask)
    return batch, first


def _node_columns(obs: dict[str, Tensor], features: FeatureConfig, pe: Tensor, b: int, n: int, m: int
                  ) -> tuple[list[Tensor], list[Tensor]]:
    """The part and surface input columns (before the masks), in :func:`agents.graph_data.collate`'s order:
    part ``[flag, type, PE(id)(, workspace)]`` (3D level: then ``on_table``, ``stable``, ``held``), surface
    ``[type, PE(id)(, workspace)]``."""
    pf = obs["part_features"][:, :n]
    sf = obs["surface_features"][:, :m]
    pcols = [torch.round(pf[..., 0:2]), pe[:n].expand(b, n, pe.shape[1])]
    scols = [torch.round(sf[..., 0:1]), pe[:m].expand(b, m, pe.shape[1])]
    if features.workspace:
        ws = _pose_input_3d(obs["part_pose"][:, :n]) if features.frames3d else obs["part_workspace"][:, :n]
        pcols.append(features.part_workspace_input(ws))
        scols.append(features.surface_workspace_input(obs["surface_workspace"][:, :m]))
    if features.frames3d:
        pcols += [torch.round(obs["part_on_table"][:, :n]).unsqueeze(-1), torch.round(obs["part_status"][:, :n])]
    return pcols, scols


def _pose_input_3d(pose: Tensor) -> Tensor:
    """(..., 13) ``[radius, x, y, z, rotation (9)]`` of ``AssemblySeq3D-v0``'s ``part_pose`` (..., 12): the radius
    computed in float64 from the float32 pose, as :func:`agents.graph_data3d.tensors_from_assembly3d` does."""
    radius = torch.hypot(pose[..., 0].double(), pose[..., 1].double()).float().unsqueeze(-1)
    return torch.cat([radius, pose], dim=-1)


def _group_equal_rows(rows: Tensor) -> tuple[Tensor | None, Tensor]:
    """``(first, inverse)`` with ``rows[first][inverse] == rows`` exactly and ``first`` one index per
    distinct row, or ``(None, _)`` when all rows differ. Rows are grouped by a random projection (a
    fixed one; float64) and the grouping is verified; on a (never observed) collision nothing is shared."""
    gen = torch.Generator().manual_seed(0)
    w = torch.rand(rows.shape[1], generator=gen, dtype=torch.float64) + 0.5
    key = rows.detach().double() @ w
    uniq, inv = torch.unique(key, return_inverse=True)
    if uniq.numel() == rows.shape[0]:
        return None, inv
    first = torch.full((uniq.numel(),), rows.shape[0], dtype=torch.long)
    first = first.scatter_reduce(0, inv, torch.arange(rows.shape[0]), reduce="amin")
    if not torch.equal(rows[first][inv], rows):
        return None, inv
    return first, inv
