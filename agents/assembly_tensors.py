"""The state-independent arrays of one assembly graph, as tensors (:class:`AssemblyTensors`), for both levels, and
how the node and edge inputs are read from them (:class:`agents.features.FeatureConfig`).

A flat assembly's graph is :class:`asp_gym.graph.AssemblyGraph`, its geometry (positions in the robot base frame,
face contacts) :mod:`asp_gym.geometry`; a 3D assembly's (``assembly.level == "frames3d"``,
:func:`tensors_from_assembly3d`) is :class:`asp_gym.graph3d.AssemblyGraph3D` with the geometry of
:mod:`agents.surface_inputs3d` and the stability facts. Every length is in metres; the inputs are in the units
the config names. Graphs and batches of them: :mod:`agents.graph_data`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from agents.features import FeatureConfig, id_features, type_features
from agents.surface_inputs3d import surface_contact_3d_m, surface_pose_3d_m
from asp_gym.assembly import Assembly
from asp_gym.assembly3d import Assembly3D
from asp_gym.envs.observation3d import part_pose_m
from asp_gym.geometry import (
    geometry_from_part_workspace,
    part_workspace_m,
    surface_contact_m,
    surface_workspace_m,
)
from asp_gym.graph import AssemblyGraph
from asp_gym.graph3d import AssemblyGraph3D
from asp_gym.stability import stability_facts

__all__ = ["AssemblyTensors", "tensors_from_assembly3d"]


@dataclass(frozen=True, eq=False)
class AssemblyTensors:
    """The state-independent arrays of one assembly graph, as tensors.

    :param part_type: (N,) int64 part-type codes.
    :param surface_type: (M,) int64 surface-type codes.
    :param surface_part: (M,) int64 owning part of each surface.
    :param relation: (M, M) float32 relation matrix (symmetric; distances [m]; see :mod:`asp_gym.graph`).
    :param workspace_m: optional (N, 3) float32 ``[radius, x, y]`` [m] of each part centre in the robot
        base frame (only used with ``FeatureConfig(workspace=True)``).
    :param surface_workspace_m: optional (M, 4) float32 ``[nx, ny, x, y]``: outward normal and face centre
        [m] of each surface in the robot base frame (idem).
    :param contact_m: optional (M, M, 4) float32 ``[facing, overlap, lo, hi]`` (lengths [m];
        :func:`asp_gym.geometry.surface_contact_m`; only used with ``contact=True``).
    :param relation_axis: the 3D level only: (M, M) int64 axis of each parallel pair (1 x, 2 y, 3 z, 0 else;
        :mod:`asp_gym.graph3d`). On that level ``workspace_m`` is (N, 13), ``surface_workspace_m`` (M, 6)
        and ``contact_m`` (M, M, 3) (:func:`tensors_from_assembly3d`).
    :param on_table: the 3D level only: (N,) bool, the part rests a face on the table top.
    :param stability: the 3D level only: the assembly's :class:`~asp_gym.stability.StabilityFacts` (the
        per-state ``[stable, held]`` part inputs).
    """

    part_type: Tensor
    surface_type: Tensor
    surface_part: Tensor
    relation: Tensor
    workspace_m: Tensor | None = None
    surface_workspace_m: Tensor | None = None
    contact_m: Tensor | None = None
    relation_axis: Tensor | None = None
    on_table: Tensor | None = None
    stability: object = None

    @property
    def level(self) -> str:
        """``"frames3d"`` for a 3D assembly's graph (it has the axis matrix), else ``"flat"``."""
        return "flat" if self.relation_axis is None else "frames3d"

    @property
    def num_parts(self) -> int:
        return int(self.part_type.shape[0])

    @property
    def num_surfaces(self) -> int:
        return int(self.surface_type.shape[0])

    @classmethod
    def from_graph(cls, graph: AssemblyGraph) -> AssemblyTensors:
        return cls(
            part_type=torch.as_tensor(np.array(graph.part_type, dtype=np.int64)),
            surface_type=torch.as_tensor(np.array(graph.surface_type, dtype=np.int64)),
            surface_part=torch.as_tensor(np.array(graph.surface_part, dtype=np.int64)),
            relation=torch.as_tensor(np.array(graph.relation, dtype=np.float32)),
        )

    @classmethod
    def from_assembly(cls, assembly: Assembly, robot=None) -> AssemblyTensors:
        """From an assembly; positions are taken in ``robot``'s base frame (None: the default robot). A 3D
        assembly (``assembly.level == "frames3d"``) gives its 3D graph (:func:`tensors_from_assembly3d`)."""
        if getattr(assembly, "level", "flat") == "frames3d":
            return tensors_from_assembly3d(assembly, robot)
        t = cls.from_graph(AssemblyGraph.from_assembly(assembly))
        ws = part_workspace_m(assembly, robot)
        sws = surface_workspace_m(assembly, robot)
        return cls(t.part_type, t.surface_type, t.surface_part, t.relation, torch.as_tensor(ws),
                   torch.as_tensor(sws), torch.as_tensor(surface_contact_m(assembly)))

    @classmethod
    def from_obs(cls, obs: Mapping[str, np.ndarray], robot=None) -> AssemblyTensors:
        """From an ``AssemblySeq-v0`` observation (padded arrays; SB3's float casts are undone).

        ``robot`` must be the env's robot: the footprints are rebuilt from ``part_workspace`` (base frame).
        An ``AssemblySeq3D-v0`` observation is refused (pass its ``info["assembly"]``).
        """
        if "surface_relation_axis" in obs:
            raise ValueError("an AssemblySeq3D-v0 observation does not carry the stability facts the 3D graph needs; "
                             "pass the Assembly3D (the env puts it in info['assembly'])")
        pmask = np.asarray(obs["part_mask"]).astype(bool)
        smask = np.asarray(obs["surface_mask"]).astype(bool)
        n, m = int(pmask.sum()), int(smask.sum())
        pf = np.asarray(obs["part_features"], dtype=np.float32)[:n]
        sf = np.asarray(obs["surface_features"], dtype=np.float32)[:m]
        rel = np.asarray(obs["surface_relation"], dtype=np.float32)[:m, :m]
        ptype = np.rint(pf[:, 1]).astype(np.int64)
        stype = np.rint(sf[:, 0]).astype(np.int64)
        spart = np.rint(np.asarray(obs["surface_part"])[:m]).astype(np.int64)
        ws = sws = contact = None
        raw_ws = obs.get("part_workspace") if hasattr(obs, "get") else None
        if raw_ws is not None:
            ws_m = np.asarray(raw_ws, dtype=np.float32)[:n]
            geom = geometry_from_part_workspace(ws_m, ptype, stype, spart, rel, robot)
            ws = torch.as_tensor(ws_m)
            sws = torch.as_tensor(surface_workspace_m(geom, robot))
            contact = torch.as_tensor(surface_contact_m(geom))
        return cls(
            part_type=torch.as_tensor(ptype),
            surface_type=torch.as_tensor(stype),
            surface_part=torch.as_tensor(spart),
            relation=torch.as_tensor(np.ascontiguousarray(rel)),
            workspace_m=ws,
            surface_workspace_m=sws,
            contact_m=contact,
        )

    @classmethod
    def coerce(cls, source, robot=None) -> AssemblyTensors:
        """From an :class:`AssemblyTensors`, :class:`Assembly`, :class:`AssemblyGraph` or observation."""
        if isinstance(source, AssemblyTensors):
            return source
        if isinstance(source, Assembly) or getattr(source, "level", None) == "frames3d":
            return cls.from_assembly(source, robot)
        if isinstance(source, AssemblyGraph):
            return cls.from_graph(source)
        if isinstance(source, Mapping) and "surface_relation" in source:
            return cls.from_obs(source, robot)
        raise TypeError(
            f"expected an Assembly, AssemblyGraph, AssemblyTensors or env observation, got {type(source).__name__}"
        )

    def edge_attr(self, cfg: FeatureConfig) -> Tensor:
        """(M, M, E) surface-surface edge attributes in the network's units, ``[i, j]`` for the edge j -> i."""
        return cfg.edge_input(self.edge_attr_m(cfg), self.surface_part)

    def edge_attr_m(self, cfg: FeatureConfig) -> Tensor:
        """(M, M, E) edge attributes ``[relation(, contact)]`` in metres (:meth:`edge_attr` before the units)."""
        _check_level(self, cfg)
        rel = self.relation.float().unsqueeze(-1)
        if cfg.frames3d:
            axis = torch.nn.functional.one_hot(self.relation_axis.long(), 4)[..., 1:].float()
            rel = torch.cat([rel, axis], dim=-1)
        if not cfg.contact:
            return rel
        if self.contact_m is None:
            raise ValueError("FeatureConfig(contact=True) needs the footprint geometry: build the graph from an "
                             "Assembly, or an observation of an env made with workspace_features=True")
        return torch.cat([rel, self.contact_m.float()], dim=-1)

    def surface_x(self, cfg: FeatureConfig, perm: Tensor | None = None, gen=None) -> Tensor:
        """(M, F_s) surface node inputs ``[surface-type, PE(surface-id)(, workspace pose)]``."""
        cols = [type_features(self.surface_type), id_features(self.num_surfaces, cfg, perm, gen)]
        if cfg.workspace:
            if self.surface_workspace_m is None:
                raise ValueError("FeatureConfig(workspace=True) needs surface poses: build the graph from an Assembly, "
                                 "or an observation of an env made with workspace_features=True")
            cols.append(cfg.surface_workspace_input(self.surface_workspace_m))
        return torch.cat(cols, dim=1)

    def part_x_static(self, cfg: FeatureConfig, perm: Tensor | None = None, gen=None) -> Tensor:
        """(N, F_p - 1 - status) static part node inputs: ``[part-type, PE(part-id)(, workspace)]`` (3D level:
        then ``on_table``)."""
        cols = [type_features(self.part_type), id_features(self.num_parts, cfg, perm, gen)]
        if cfg.workspace:
            if self.workspace_m is None:
                raise ValueError("FeatureConfig(workspace=True) needs part positions: build the graph from an "
                                 "Assembly, or an observation of an env made with workspace_features=True")
            cols.append(cfg.part_workspace_input(self.workspace_m))
        if cfg.frames3d:
            cols.append(self.on_table.float().reshape(-1, 1))
        return torch.cat(cols, dim=1)


def _check_level(t: AssemblyTensors, cfg: FeatureConfig) -> None:
    if t.level != cfg.level:
        raise ValueError(f"the network reads {cfg.level!r} assembly graphs, this assembly is {t.level!r}: plan a "
                         f"{cfg.level} assembly, or train on a {t.level} dataset")


def tensors_from_assembly3d(assembly: Assembly3D, robot=None, stability=None):
    """The :class:`AssemblyTensors` of a 3D assembly (``level="frames3d"``).

    :param robot: the robot whose base frame the poses use (None: the default robot).
    :param stability: the assembly's :class:`~asp_gym.stability.StabilityFacts` (e.g. a record's
        ``table.stability``; None: computed from the assembly).
    """
    if not isinstance(assembly, Assembly3D):
        raise TypeError(f"tensors_from_assembly3d: expected an Assembly3D, got {type(assembly).__name__}")
    g = AssemblyGraph3D.from_assembly(assembly)
    pose = part_pose_m(assembly, robot).astype(np.float64)
    radius = np.hypot(pose[:, 0], pose[:, 1])
    ws = np.column_stack([radius, pose[:, :3], pose[:, 3:]]).astype(np.float32)
    return AssemblyTensors(
        part_type=torch.as_tensor(np.array(g.part_type, dtype=np.int64)),
        surface_type=torch.as_tensor(np.array(g.surface_type, dtype=np.int64)),
        surface_part=torch.as_tensor(np.array(g.surface_part, dtype=np.int64)),
        relation=torch.as_tensor(np.array(g.relation, dtype=np.float32)),
        workspace_m=torch.as_tensor(ws),
        surface_workspace_m=torch.as_tensor(surface_pose_3d_m(assembly, robot)),
        contact_m=torch.as_tensor(surface_contact_3d_m(assembly)),
        relation_axis=torch.as_tensor(np.array(g.relation_axis, dtype=np.int64)),
        on_table=torch.as_tensor(np.array(assembly.on_table, dtype=bool)),
        stability=stability if stability is not None else stability_facts(assembly),
    )
