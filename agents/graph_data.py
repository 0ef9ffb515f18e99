"""Assembly graphs as model inputs: PyG ``HeteroData`` and fast dense batches.

The thesis's assembly graph (Sec. 4.2) at state ``S`` has

* part nodes with input ``[assembled-flag, part-type, PE(part-id)]``;
* surface nodes with input ``[surface-type, PE(surface-id)]``;
* surface-surface edges: the complete graph over surfaces, self loops included, each with a 1-d edge
  attribute, the relation value ``R[i, j]`` (1 same part, -1 orthogonal, parallel distance, 0 self;
  optionally four more, see :attr:`agents.features.FeatureConfig.contact`);
* surface-to-part edges: each surface to the part that owns it (no attribute).

On the 3D level (``assembly.level == "frames3d"``, :mod:`agents.graph_data3d`) the graph has six surfaces per
part, the edge attribute also carries the axis of each parallel pair and the part input ends with the
state's ``[stable, held]`` flags (:func:`part_inputs`); ``FeatureConfig(level="frames3d")`` reads it.

How node inputs are encoded is :class:`agents.features.FeatureConfig`; the geometric inputs (positions in
the robot base frame, face contacts) come from :mod:`asp_gym.geometry`, for the robot given (the robot of
the dataset; its base pose matters). :class:`AssemblyTensors` holds every length in metres; the node and
edge inputs are in the units the config names (``FeatureConfig.relation_unit_m`` and siblings: the
relation and contact lengths in centimetres by default, as the thesis and the trained models read them).

Two representations of the same graphs:

* :func:`assembly_to_heterodata` / :func:`obs_to_heterodata` build a PyG :class:`HeteroData` (node
  types ``"part"``, ``"surface"``; edge types ``("surface", "relation", "surface")`` with
  ``edge_attr`` (E, 1) and ``("surface", "part_of", "part")``). Batch them with PyG's ``Batch``.
* :class:`DenseBatch` (built by :func:`collate`) pads G assemblies and B states of those assemblies
  into dense tensors. The surface part of the graph does not depend on the state, so states of one
  assembly share it; the network's fast path (:meth:`GraphAssemblyNetwork.forward_dense`) uses this to
  compute state-independent layers once per assembly. Training and planning use it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor
from torch_geometric.data import HeteroData

from agents.features import FeatureConfig, id_features, type_features
from asp_gym.assembly import Assembly
from asp_gym.geometry import (
    geometry_from_part_workspace,
    part_workspace_m,
    surface_contact_m,
    surface_workspace_m,
)
from asp_gym.graph import AssemblyGraph

__all__ = [
    "AssemblyTensors",
    "assembly_to_heterodata",
    "obs_to_heterodata",
    "DenseBatch",
    "collate",
    "state_flags",
    "part_inputs",
    "state_of_obs",
    "SS_EDGE",
    "SP_EDGE",
]

SS_EDGE = ("surface", "relation", "surface")
"""Edge type of the complete surface-surface graph (edge_attr = relation value)."""
SP_EDGE = ("surface", "part_of", "part")
"""Edge type from each surface to the part owning it."""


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
        and ``contact_m`` (M, M, 3) (:mod:`agents.graph_data3d`).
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
        assembly (``assembly.level == "frames3d"``) gives its 3D graph (:mod:`agents.graph_data3d`)."""
        if getattr(assembly, "level", "flat") == "frames3d":
            from agents.graph_data3d import tensors_from_assembly3d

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
        from agents.graph_data3d import state_status

        cols.append(state_status(assemblies, graph_index, states, np_) * pmask.unsqueeze(-1))
    return torch.cat(cols, dim=-1)


def state_flags(states: Tensor, num_parts: int) -> Tensor:
    """(B, num_parts) float32 assembled-flags of int64 bitmask states (B,)."""
    bits = torch.arange(num_parts, dtype=torch.long)
    return ((states.reshape(-1, 1) >> bits) & 1).float()


def _perms(t: AssemblyTensors, cfg: FeatureConfig, gen) -> tuple[Tensor | None, Tensor | None]:
    pp = torch.randperm(t.num_parts, generator=gen) if cfg.permute_parts else None
    sp = torch.randperm(t.num_surfaces, generator=gen) if cfg.permute_surfaces else None
    return pp, sp


def assembly_to_heterodata(
    source: Assembly | AssemblyGraph | AssemblyTensors,
    state: int = 0,
    features: FeatureConfig | None = None,
    target: int | Sequence[int] | None = None,
    generator: torch.Generator | None = None,
    robot=None,
) -> HeteroData:
    """The assembly graph at ``state`` as a PyG :class:`HeteroData`.

    :param source: the assembly (or its graph arrays).
    :param state: bitmask of placed parts.
    :param features: feature construction (default: the thesis's).
    :param target: optional multi-hot expert target, as a bitmask or a 0/1 sequence of length N; stored
        as ``data["part"].y`` (N,) float32.
    :param generator: torch generator for stochastic features (random encodings, permutations).
    :param robot: the robot whose base frame the geometric inputs use (None: the default robot).
    :return: ``data["part"].x`` (N, F_p), ``data["surface"].x`` (M, F_s), ``data[SS_EDGE].edge_index``
        (2, M*M) with ``edge_attr`` (M*M, 1), ``data[SP_EDGE].edge_index`` (2, M).
    """
    cfg = features or FeatureConfig()
    t = AssemblyTensors.coerce(source, robot)
    n, m = t.num_parts, t.num_surfaces
    pperm, sperm = _perms(t, cfg, generator)
    data = HeteroData()
    data["part"].x = part_inputs([t], torch.zeros(1, dtype=torch.long), torch.tensor([int(state)]),
                                 t.part_x_static(cfg, pperm, generator).unsqueeze(0), cfg)[0]
    data["surface"].x = t.surface_x(cfg, sperm, generator)
    idx = torch.arange(m)
    src, dst = idx.repeat(m), idx.repeat_interleave(m)  # edge j -> i for every (i, j)
    data[SS_EDGE].edge_index = torch.stack([src, dst])
    data[SS_EDGE].edge_attr = t.edge_attr(cfg)[dst, src]
    data[SP_EDGE].edge_index = torch.stack([idx, t.surface_part])
    if target is not None:
        if isinstance(target, (int, np.integer)):
            y = state_flags(torch.tensor([int(target)]), n)[0]
        else:
            y = torch.as_tensor(np.asarray(target, dtype=np.float32))
            if y.shape != (n,):
                raise ValueError(f"target has shape {tuple(y.shape)}, expected ({n},)")
        data["part"].y = y
    return data


def state_of_obs(obs: Mapping[str, np.ndarray]) -> int:
    """The bitmask state of an ``AssemblySeq-v0`` observation (its assembled-flags)."""
    n = int(np.asarray(obs["part_mask"]).astype(bool).sum())
    flags = np.rint(np.asarray(obs["part_features"], dtype=np.float32)[:n, 0]).astype(np.int64)
    return int(sum(int(f) << i for i, f in enumerate(flags)))


def obs_to_heterodata(obs: Mapping[str, np.ndarray], features: FeatureConfig | None = None,
                      generator: torch.Generator | None = None, robot=None) -> HeteroData:
    """The graph of an ``AssemblySeq-v0`` observation (padding removed) as :class:`HeteroData`.

    :param robot: the env's robot (needed for the geometric inputs only).
    """
    t = AssemblyTensors.from_obs(obs, robot)
    return assembly_to_heterodata(t, state_of_obs(obs), features, generator=generator)


# --------------------------------------------------------------------------------------- dense batches
@dataclass
class DenseBatch:
    """G padded assemblies and B states of them (the network's fast path).

    Shapes: ``Ms``/``Np`` are the largest surface/part counts in the batch.

    :param x_surface: (G, Ms, F_s) surface inputs.
    :param relation: (G, Ms, Ms, E) edge attributes (relation value first), ``[g, i, j]`` for edge j -> i.
    :param surface_mask: (G, Ms) bool, real surfaces.
    :param surface_part: (G, Ms) int64 owning part (0 on padding).
    :param graph_index: (B,) int64, the assembly of each state.
    :param x_part: (B, Np, F_p) part inputs; column 0 is the assembled-flag.
    :param part_mask: (B, Np) bool, real parts.
    :param target: optional (B, Np) float32 multi-hot expert targets.
    """

    x_surface: Tensor
    relation: Tensor
    surface_mask: Tensor
    surface_part: Tensor
    graph_index: Tensor
    x_part: Tensor
    part_mask: Tensor
    target: Tensor | None = None

    @property
    def num_states(self) -> int:
        return int(self.graph_index.shape[0])

    @property
    def flags(self) -> Tensor:
        """(B, Np) assembled-flags."""
        return self.x_part[..., 0]


def collate(
    assemblies: Sequence[AssemblyTensors],
    graph_index: Sequence[int] | Tensor,
    states: Sequence[int] | Tensor,
    targets: Sequence[int] | Tensor | None = None,
    features: FeatureConfig | None = None,
    generator: torch.Generator | None = None,
) -> DenseBatch:
    """Pad assemblies and states into a :class:`DenseBatch`.

    :param assemblies: the G assemblies.
    :param graph_index: (B,) index into ``assemblies`` of each state.
    :param states: (B,) bitmask states.
    :param targets: optional (B,) bitmask expert targets.
    :param features: feature construction (default: the thesis's).
    :param generator: torch generator for stochastic features; ids are permuted per assembly.
    """
    cfg = features or FeatureConfig()
    g = len(assemblies)
    ms = max(a.num_surfaces for a in assemblies)
    np_ = max(a.num_parts for a in assemblies)
    xs = torch.zeros(g, ms, cfg.surface_dim)
    rel = torch.zeros(g, ms, ms, cfg.edge_dim)
    smask = torch.zeros(g, ms, dtype=torch.bool)
    sown = torch.zeros(g, ms, dtype=torch.long)
    pstatic = torch.zeros(g, np_, cfg.part_dim - 1 - cfg.status_dim)
    pmask_g = torch.zeros(g, np_, dtype=torch.bool)
    for k, a in enumerate(assemblies):
        m, n = a.num_surfaces, a.num_parts
        pperm, sperm = _perms(a, cfg, generator) if cfg.stochastic else (None, None)
        xs[k, :m] = a.surface_x(cfg, sperm, generator)
        rel[k, :m, :m] = a.edge_attr_m(cfg)
        smask[k, :m] = True
        sown[k, :m] = a.surface_part
        pstatic[k, :n] = a.part_x_static(cfg, pperm, generator)
        pmask_g[k, :n] = True
    rel = cfg.edge_input(rel, sown)  # the units once for the whole batch (padding stays zero)
    gi = torch.as_tensor(graph_index, dtype=torch.long).reshape(-1)
    st = torch.as_tensor(states, dtype=torch.long).reshape(-1)
    pmask = pmask_g[gi]
    x_part = part_inputs(assemblies, gi, st, pstatic[gi], cfg)
    y = None
    if targets is not None:
        y = state_flags(torch.as_tensor(targets, dtype=torch.long).reshape(-1), np_) * pmask
    return DenseBatch(xs, rel, smask, sown, gi, x_part, pmask, y)
