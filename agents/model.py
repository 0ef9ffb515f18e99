"""The Graph Assembly Network (thesis Sec. 4.3, Fig. 4.3, Table 4.1).

Update rule (one surface block, for surface node i with neighbours j over the complete surface graph,
self loop included; GATv2 of Brody et al., 2021)::

    e_ij    = a^T LeakyReLU_0.15(W_l h_j + W_r h_i + W_e r_ij)          r_ij = relation value (1-d)
    alpha_ij = softmax_j(e_ij)          (dropout on alpha during training)
    h_i'    = tanh(InstanceNorm_graph(sum_j alpha_ij W_l h_j + b))

A part block is the same layer on the bipartite surface -> part edges (each part pools its own surfaces;
the part's input enters through ``W_r``), followed by a per-graph instance norm and tanh. The head is a
linear layer + sigmoid per part node: the probability that placing that part now agrees with the expert.

Named configurations (:func:`network_config`; a :class:`NetworkConfig` can change any field of either):

* ``"thesis"``: as in the thesis. The surface blocks never see the state; the assembled-flag of a part
  enters only the part block, as that part's own input, where GATv2 uses it to weigh the part's own
  surfaces, and afterwards through the per-graph statistics of the part-level instance norm. A part
  cannot see *which* other parts are placed, and the per-graph instance norm before a linear head pins
  the mean logit over a graph's parts, so "all parts placeable" and "one part placeable" are hard to
  express. Measured: it does not fit this environment's expert (benchmarks/ablations.py has the
  changes that make it learn).
* ``"relational"``: the same surface and part blocks, then ``relation_layers`` (3) of relational
  attention over the complete *part* graph, with the assembled-flags as inputs and learned part-pair edge
  features (a mean over the two parts' surface pairs of an MLP of both surface embeddings and their
  relation value), plus the geometric inputs of :class:`~agents.features.FeatureConfig` (``contact``,
  ``workspace``). Per target part i and source part j (heads h, width d, edge feature e_ij)::

      a_ij = softmax_j( q_i . (k_j + W_e e_ij) / sqrt(d) )        q, k, v = linear([x, flag])
      x_i' = tanh(LayerNorm(W_o sum_j a_ij (v_j + W_e e_ij) + W_s [x_i, flag_i]))

  (the update of PyG's ``TransformerConv`` with edge features and a root weight, plus a norm). The pair
  features depend only on the assembly, so they are computed once per assembly; the relational layers
  cost O(N^2) per state, not O(M^2).

``state_blocks`` final surface blocks may also take the owning part's assembled-flag as an input channel
(any configuration).

Two equivalent forward paths: :meth:`GraphAssemblyNetwork.forward` on a (batched) PyG ``HeteroData``
with PyG's ``GATv2Conv``/``InstanceNorm``, and :meth:`GraphAssemblyNetwork.forward_dense` on a
:class:`~agents.graph_data.DenseBatch` with the same parameters in dense tensor form (about twice as fast
on CPU for these complete graphs, and it shares state-independent layers across states). Tests check that
the two agree. The dense path's layers are :mod:`agents.dense_gat_layers` and :mod:`agents.relation_layers`
(the same rules, computed in a cheaper order); its state-independent blocks run in groups of assemblies of
equal surface count, each cut to its own width.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn
from torch_geometric.data import HeteroData
from torch_geometric.nn import GATv2Conv
from torch_geometric.nn.norm import InstanceNorm
from torch_geometric.utils import scatter, to_dense_adj, to_dense_batch

from agents.dense_gat_layers import dense_gatv2, dense_gatv2_flagged, dense_norm, dense_pool, dropout_noise
from agents.graph_data import SP_EDGE, SS_EDGE, DenseBatch
from agents.model_config import NORMS, VARIANTS, NetworkConfig, network_config
from agents.relation_layers import PairEncoder, PartRelationLayer

__all__ = ["NetworkConfig", "network_config", "VARIANTS", "NORMS", "GraphAssemblyNetwork", "PairEncoder",
           "PartRelationLayer", "pooled_latent"]

class GraphAssemblyNetwork(nn.Module):
    """The Graph Assembly Network: surface blocks, part blocks and a per-part sigmoid head.

    ``GraphAssemblyNetwork()`` is the thesis-sized model (51,701 trainable parameters with the defaults:
    3 x GATv2 surface blocks 39,950 + 1 GATv2 part block 10,904 + 4 affine instance norms 752 + head 95).
    ``GraphAssemblyNetwork(network_config("relational"))`` adds 3 relational layers, the pair encoder and
    the geometric inputs (203,309).

    :param config: a :class:`NetworkConfig` (default: the thesis's).

    Shapes: a batch with P part nodes and S surface nodes gives logits (P,) from :meth:`forward`; a
    :class:`DenseBatch` with B states and at most Np parts gives logits (B, Np) from :meth:`forward_dense`.
    """

    def __init__(self, config: NetworkConfig | None = None) -> None:
        super().__init__()
        cfg = NetworkConfig() if config is None else config
        if not isinstance(cfg, NetworkConfig):
            raise TypeError(f"GraphAssemblyNetwork(config) takes a NetworkConfig, got {type(cfg).__name__}; "
                            "use agents.network_config('thesis' | 'relational', ...)")
        self.config = cfg
        c, h = cfg.hidden_channels, cfg.heads
        fs, fp = cfg.features.surface_dim, cfg.features.part_dim
        first_state = cfg.surface_blocks - cfg.state_blocks
        self.surface_convs = nn.ModuleList()
        self.surface_norms = nn.ModuleList()
        for i in range(cfg.surface_blocks):
            cin = (fs if i == 0 else c) + (1 if i >= first_state else 0)
            self.surface_convs.append(GATv2Conv(
                cin, c, heads=h, concat=False, negative_slope=cfg.negative_slope, dropout=cfg.dropout,
                add_self_loops=False, edge_dim=cfg.features.edge_dim))
            self.surface_norms.append(_make_norm(cfg, c))
        self.part_convs = nn.ModuleList()
        self.part_norms = nn.ModuleList()
        for k in range(cfg.part_blocks):
            self.part_convs.append(GATv2Conv(
                (c, fp if k == 0 else c), c, heads=h, concat=False, negative_slope=cfg.negative_slope,
                dropout=cfg.dropout, add_self_loops=False))
            self.part_norms.append(_make_norm(cfg, c))
        self.first_state_block = first_state
        self.pair = None
        self.relation = nn.ModuleList()
        if cfg.relation_layers:
            cs = c if first_state > 0 else fs  # width of the state-independent surface embeddings
            self.pair = PairEncoder(cs, cfg.pair_channels, cfg.features.edge_dim)
            for _ in range(cfg.relation_layers):
                self.relation.append(PartRelationLayer(c + 1, c, cfg.relation_heads, cfg.pair_channels, cfg.dropout))
        self.head = nn.Linear(c, 1)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        for m in (*self.surface_convs, *self.surface_norms, *self.part_convs, *self.part_norms, *self.relation):
            if hasattr(m, "reset_parameters"):
                m.reset_parameters()
        if self.pair is not None:
            self.pair.reset_parameters()
        self.head.reset_parameters()

    def num_parameters(self) -> int:
        """Number of trainable parameters."""
        return sum(p.numel() for p in self.parameters() if p.requires_grad)

    # ----------------------------------------------------------------------------- sparse (PyG) path
    def embed(self, data: HeteroData) -> Tensor:
        """Part node embeddings (P, hidden_channels) of a (batched) :class:`HeteroData`."""
        xs, xp = data["surface"].x, data["part"].x
        ei_ss = data[SS_EDGE].edge_index
        ea = data[SS_EDGE].edge_attr
        ei_sp = data[SP_EDGE].edge_index
        bs = _batch_vector(data["surface"], xs)
        bp = _batch_vector(data["part"], xp)
        ns = int(bs.max()) + 1 if bs.numel() else 1
        npg = int(bp.max()) + 1 if bp.numel() else 1
        flag_s = torch.zeros(xs.shape[0], 1, dtype=xs.dtype)
        flag_s[ei_sp[0], 0] = xp[ei_sp[1], 0]
        h = xs
        h_shared = xs
        for i, (conv, norm) in enumerate(zip(self.surface_convs, self.surface_norms, strict=True)):
            if i >= self.first_state_block:
                h = torch.cat([h, flag_s], dim=1)
            h = torch.tanh(_sparse_norm(norm, conv(h, ei_ss, ea), bs, ns))
            if i + 1 == self.first_state_block:
                h_shared = h
        hp = xp
        for conv, norm in zip(self.part_convs, self.part_norms, strict=True):
            hp = torch.tanh(_sparse_norm(norm, conv((h, hp), ei_sp), bp, npg))
        if self.relation:
            # the part graph is complete: run the relational layers on dense per-graph tensors
            hs_d, smask = to_dense_batch(h_shared, bs, batch_size=ns)
            rel_d = to_dense_adj(ei_ss, bs, edge_attr=ea, batch_size=ns).transpose(1, 2)  # [g, dst, src]
            owner = torch.zeros(xs.shape[0], dtype=torch.long)
            owner[ei_sp[0]] = ei_sp[1]
            part_ptr = torch.cumsum(torch.bincount(bp, minlength=npg), 0) - torch.bincount(bp, minlength=npg)
            owner_d, _ = to_dense_batch(owner - part_ptr[bs], bs, batch_size=ns)
            hp_d, pmask = to_dense_batch(hp, bp, batch_size=npg)
            flags_d, _ = to_dense_batch(xp[:, 0], bp, batch_size=npg)
            e = self.pair(hs_d, rel_d, owner_d, smask, hp_d.shape[1])
            hp = self._relate(hp_d, flags_d, e, pmask)[pmask]
        return hp

    def _relate(self, hp: Tensor, flags: Tensor, e: Tensor, pmask: Tensor) -> Tensor:
        x = hp
        for layer in self.relation:
            x = layer(torch.cat([x, flags.unsqueeze(-1)], dim=-1), e, pmask)
        return x

    def forward(self, data: HeteroData) -> Tensor:
        """Per-part logits (P,) of a (batched) :class:`HeteroData`; ``sigmoid`` gives probabilities."""
        return self.head(self.embed(data)).squeeze(-1)

    # ----------------------------------------------------------------------------- dense path
    def shared_surfaces(self, b: DenseBatch, by_count: bool = True) -> Tensor:
        """Output (G, Ms, C) of the state-independent surface blocks (the input features when there are none).

        Pass it to :meth:`embed_dense` / :meth:`forward_dense` as ``shared`` to reuse it for other states
        of the same assemblies (the planner does). Assemblies are run in groups of equal surface count, each
        cut to its own width (the blocks cost O(M^2) per assembly); the dropout masks are drawn for the
        padded batch first, as one pass over it would draw them.

        :param by_count: run the groups of equal surface count apart (False: the padded batch in one pass, the
            same values up to float rounding; cheaper for a few assemblies, where each group's pass costs more
            in calls than the padding costs in arithmetic).
        """
        blocks = list(zip(self.surface_convs[: self.first_state_block],
                          self.surface_norms[: self.first_state_block], strict=True))
        if not blocks:
            return b.x_surface
        g, ms = b.surface_mask.shape
        noise = [dropout_noise((g, ms, ms, conv.heads), conv.dropout, self.training, b.x_surface.dtype)
                 for conv, _ in blocks]
        groups = _surface_groups(b.surface_mask) if by_count else None
        if groups is None:
            return self._surface_blocks(blocks, b.x_surface, b.relation, b.surface_mask, noise)
        out = b.x_surface.new_zeros(g, ms, self.config.hidden_channels)
        for idx, m in groups:
            sub = [None if z is None else z[idx, :m, :m] for z in noise]
            out[idx, :m] = self._surface_blocks(blocks, b.x_surface[idx, :m], b.relation[idx, :m, :m],
                                                b.surface_mask[idx, :m], sub)
        return out

    def _surface_blocks(self, blocks, h: Tensor, rel: Tensor, mask: Tensor, noise: list) -> Tensor:
        for (conv, norm), z in zip(blocks, noise, strict=True):
            h = torch.tanh(dense_norm(norm, dense_gatv2(conv, h, rel, mask, self.training, z), mask))
        return h

    def pair_features(self, shared: Tensor, b: DenseBatch, num_parts: int, by_count: bool = True) -> Tensor:
        """The pair encoder's (G, N, N, P) features of ``b``'s assemblies from their :meth:`shared_surfaces`, in
        groups of equal surface count (``by_count``, as in shared_surfaces); zeros for pairs of padding parts.
        State-independent: pass them to :meth:`embed_dense` as ``pairs`` to reuse them (the RL inference cache
        does)."""
        groups = _surface_groups(b.surface_mask) if by_count else None
        if groups is None:
            return self.pair(shared, b.relation, b.surface_part, b.surface_mask, num_parts)
        out = shared.new_zeros(shared.shape[0], num_parts, num_parts, self.config.pair_channels)
        for idx, m in groups:
            out[idx] = self.pair(shared[idx, :m], b.relation[idx, :m, :m], b.surface_part[idx, :m],
                                 b.surface_mask[idx, :m], num_parts)
        return out

    def embed_dense(self, b: DenseBatch, shared: Tensor | None = None, pairs: Tensor | None = None) -> Tensor:
        """Part embeddings (B, Np, hidden_channels) of a :class:`DenseBatch` (zeros on padding).

        :param shared: optional precomputed :meth:`shared_surfaces` of ``b``'s assemblies.
        :param pairs: optional precomputed :meth:`pair_features` (G, Np, Np, P) of ``b``'s assemblies (with
            ``shared``; relational networks only).
        """
        gi = b.graph_index
        if shared is None:
            shared = self.shared_surfaces(b)
        h = shared
        per_state = self.first_state_block < len(self.surface_convs)
        if per_state:
            owner = b.surface_part[gi]
            smask = b.surface_mask[gi]
            flag_s = b.flags.gather(1, owner) * smask
            blocks = list(zip(self.surface_convs[self.first_state_block:],
                              self.surface_norms[self.first_state_block:], strict=True))
            conv, norm = blocks[0]
            # First state-aware block: exact GATv2 with its attention logits precomputed per assembly for the
            # four (flag_i, flag_j) combinations, so the (M, M, C) work is shared by all states.
            h = dense_gatv2_flagged(conv, h, b.relation, b.surface_mask, gi, flag_s, self.training)
            h = torch.tanh(dense_norm(norm, h, smask))
            rel = b.relation[gi] if len(blocks) > 1 else None
            for conv, norm in blocks[1:]:
                h = torch.cat([h, flag_s.unsqueeze(-1)], dim=-1)
                h = torch.tanh(dense_norm(norm, dense_gatv2(conv, h, rel, smask, self.training), smask))
        owner = b.surface_part[gi]
        smask_b = b.surface_mask[gi]
        hp = b.x_part
        for conv, norm in zip(self.part_convs, self.part_norms, strict=True):
            xl = conv.lin_l(h)
            if not per_state:
                xl = xl[gi]
            hp = torch.tanh(dense_norm(norm, dense_pool(conv, xl, hp, owner, smask_b, self.training),
                                        b.part_mask))
        if self.relation:
            e = (self.pair_features(shared, b, hp.shape[1]) if pairs is None else pairs)[gi]
            hp = self._relate(hp, b.flags, e, b.part_mask)
        return hp

    def forward_dense(self, b: DenseBatch, shared: Tensor | None = None) -> Tensor:
        """Per-part logits (B, Np) of a :class:`DenseBatch` (padding entries are meaningless)."""
        return self.head(self.embed_dense(b, shared)).squeeze(-1)

    @torch.no_grad()
    def predict_dense(self, b: DenseBatch, shared: Tensor | None = None) -> Tensor:
        """Probabilities (B, Np) in eval mode, 0 on padding (restores the training flag)."""
        was = self.training
        self.eval()
        try:
            return torch.sigmoid(self.forward_dense(b, shared)) * b.part_mask
        finally:
            self.train(was)


def pooled_latent(model: GraphAssemblyNetwork, batch: HeteroData | DenseBatch) -> Tensor:
    """Graph-level latent: channel-wise mean of the part node embeddings (thesis Sec. 4.5.1), (B, C)."""
    if isinstance(batch, DenseBatch):
        hp = model.embed_dense(batch)
        m = batch.part_mask.unsqueeze(-1).float()
        return (hp * m).sum(1) / m.sum(1).clamp(min=1.0)
    hp = model.embed(batch)
    bp = _batch_vector(batch["part"], hp)
    return scatter(hp, bp, dim=0, dim_size=int(bp.max()) + 1 if bp.numel() else 1, reduce="mean")


def _batch_vector(store, x: Tensor) -> Tensor:
    b = getattr(store, "batch", None)
    return b if b is not None else torch.zeros(x.shape[0], dtype=torch.long)


def _surface_groups(mask: Tensor) -> list[tuple[Tensor, int]] | None:
    """``[(assemblies, surface count)]`` of a (G, Ms) surface mask whose real surfaces come first, one entry per
    count; None when there is only one count (or a mask with gaps), so the padded batch runs as it is."""
    counts = mask.sum(1)
    sizes = torch.unique(counts).tolist()
    if len(sizes) <= 1 or not torch.equal(mask, torch.arange(mask.shape[1]) < counts.unsqueeze(1)):
        return None
    return [(torch.nonzero(counts == m).squeeze(1), int(m)) for m in sizes if m > 0]


def _make_norm(cfg: NetworkConfig, c: int) -> nn.Module:
    if cfg.norm == "instance":
        return InstanceNorm(c, affine=cfg.norm_affine)
    if cfg.norm == "layer":
        return nn.LayerNorm(c, elementwise_affine=cfg.norm_affine)
    return nn.Identity()


def _sparse_norm(norm: nn.Module, x: Tensor, batch: Tensor, size: int) -> Tensor:
    if isinstance(norm, InstanceNorm):
        return norm(x, batch, batch_size=size)
    return norm(x)
