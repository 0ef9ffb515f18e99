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
state's ``[stable, held]`` flags (:func:`agents.state_inputs.part_inputs`); ``FeatureConfig(level="frames3d")``
reads it.

How node inputs are encoded is :class:`agents.features.FeatureConfig`; the state-independent arrays of one graph
are :class:`agents.assembly_tensors.AssemblyTensors` (every length in metres; the geometric inputs, positions in
the robot base frame and face contacts, for the robot given: the robot of the dataset, its base pose matters);
the node and edge inputs are in the units the config names (``FeatureConfig.relation_unit_m`` and siblings: the
relation and contact lengths in centimetres by default, as the thesis and the trained models read them). The
state's part inputs are :mod:`agents.state_inputs`. This module re-exports :class:`AssemblyTensors`,
:func:`state_flags` and :func:`part_inputs`.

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

from agents.assembly_tensors import AssemblyTensors
from agents.features import FeatureConfig
from agents.state_inputs import part_inputs, state_flags
from asp_gym.assembly import Assembly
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
