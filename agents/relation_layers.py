"""The part-level layers of the relational Graph Assembly Network (dense, over the complete part graph):
the learned part-pair edge features (:class:`PairEncoder`) and relational attention with those edge features
(:class:`PartRelationLayer`).

Both compute the update rules in their docstrings in a factored order that never builds the large
per-pair tensors of the rule as written (``benchmarks/results/profile_model.md`` has the speed against the
unfactored code, which ``tests/_support/model_reference.py`` keeps):

* the edge projection ``W_e e_ij`` (B, N, N, heads * d) is never formed: ``q_i . W_e e_ij`` is
  ``(W_e^T q_i) . e_ij`` and ``sum_j a_ij W_e e_ij`` is ``W_e sum_j a_ij e_ij`` per head, contractions
  over the pair width P instead of the head width;
* ``W_2`` of the pair MLP is applied after the mean over surface pairs (it is affine, so the mean commutes),
  on (G, N, N, P) instead of (G, M, M, P).

The attention coefficients keep the rule's (B, N, N, heads) layout, so the dropout on them draws the same
random numbers as before the factoring: a seeded training run is the same run up to float rounding.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from agents.dense_gat_layers import thin_linear

__all__ = ["PairEncoder", "PartRelationLayer"]


class PairEncoder(nn.Module):
    """Learned part-pair edge features from the state-independent surface embeddings.

    ``e_pq = mean over surfaces s of p, t of q of  W_2 tanh(W_s h_s + W_t h_t + w_r r_st + b) + b_2``.

    :param in_channels: surface embedding size.
    :param pair_channels: output size P.
    :param edge_dim: surface-surface edge attribute size E.

    Shapes: h (G, M, C), rel (G, M, M, E) (``[g, s, t]`` for the edge t -> s), owner (G, M) part index,
    mask (G, M) -> (G, N, N, P) with ``[g, p, q]`` the feature of the edge from part q to part p (zeros for
    pairs without surfaces, e.g. padding).
    """

    def __init__(self, in_channels: int, pair_channels: int, edge_dim: int = 1) -> None:
        super().__init__()
        self.lin_s = nn.Linear(in_channels, pair_channels)
        self.lin_t = nn.Linear(in_channels, pair_channels, bias=False)
        self.lin_r = nn.Linear(edge_dim, pair_channels, bias=False)
        self.lin_out = nn.Linear(pair_channels, pair_channels)

    def reset_parameters(self) -> None:
        for m in (self.lin_s, self.lin_t, self.lin_r, self.lin_out):
            m.reset_parameters()

    def forward(self, h: Tensor, rel: Tensor, owner: Tensor, mask: Tensor, num_parts: int) -> Tensor:
        g, m, _ = h.shape
        k = self.lin_out.in_features
        phi = thin_linear(rel, self.lin_r.weight)  # (G, s, t, K)
        phi = phi.add_(self.lin_s(h).unsqueeze(2)).add_(self.lin_t(h).unsqueeze(1)).tanh_()
        one = F.one_hot(owner.clamp(min=0), num_parts).to(h.dtype) * mask.unsqueeze(-1).to(h.dtype)  # (G, M, N)
        one_t = one.transpose(1, 2)  # (G, N, M)
        # sum over s of p: (G, N, M) @ (G, M, M * K); then over t of q
        by_p = torch.bmm(one_t, phi.reshape(g, m, m * k)).view(g, num_parts, m, k)
        total = torch.matmul(one_t.unsqueeze(1), by_p)  # (G, N, M, K) -> (G, N(p), N(q), K)
        size = one.sum(1)  # (G, N) surfaces per part
        count = size.unsqueeze(2) * size.unsqueeze(1)  # (G, p, q)
        out = F.linear(total, self.lin_out.weight) + count.unsqueeze(-1) * self.lin_out.bias
        return out / count.clamp(min=1.0).unsqueeze(-1)


class PartRelationLayer(nn.Module):
    """Multi-head attention over the complete part graph with edge features (dense; TransformerConv-style).

    ``a_ij = softmax_j(q_i . (k_j + W_e e_ij) / sqrt(d))``,
    ``x_i' = tanh(LayerNorm(W_o sum_j a_ij (v_j + W_e e_ij) + W_s x_i))``; padded parts are never attended
    and come out as zeros.

    :param in_channels: input size (part embedding + assembled-flag).
    :param out_channels: output size C (the heads have width ``d = C // heads``).
    :param heads: attention heads.
    :param edge_channels: pair feature size P.
    :param dropout: dropout on the attention coefficients.

    Shapes: x (B, N, in), e (B, N, N, P) (``[b, i, j]`` for the edge j -> i), mask (B, N) -> (B, N, C).
    """

    def __init__(self, in_channels: int, out_channels: int, heads: int, edge_channels: int, dropout: float = 0.0):
        super().__init__()
        self.heads, self.dim = heads, out_channels // heads
        hc = heads * self.dim
        self.lin_q = nn.Linear(in_channels, hc)
        self.lin_k = nn.Linear(in_channels, hc)
        self.lin_v = nn.Linear(in_channels, hc)
        self.lin_e = nn.Linear(edge_channels, hc, bias=False)
        self.lin_o = nn.Linear(hc, out_channels)
        self.lin_s = nn.Linear(in_channels, out_channels)
        self.norm = nn.LayerNorm(out_channels)
        self.dropout = dropout

    def reset_parameters(self) -> None:
        for m in (self.lin_q, self.lin_k, self.lin_v, self.lin_e, self.lin_o, self.lin_s, self.norm):
            m.reset_parameters()

    def forward(self, x: Tensor, e: Tensor, mask: Tensor) -> Tensor:
        b, n, _ = x.shape
        h, d = self.heads, self.dim
        hc = h * d
        lins = (self.lin_q, self.lin_k, self.lin_v, self.lin_s)
        qkvs = F.linear(x, torch.cat([m.weight for m in lins]), torch.cat([m.bias for m in lins]))
        q, k, v, root = qkvs.split([hc, hc, hc, self.lin_s.out_features], dim=-1)
        q, k, v = q.view(b, n, h, d), k.view(b, n, h, d), v.view(b, n, h, d)
        w_e = self.lin_e.weight.view(h, d, -1)  # (H, d, P)
        q_e = torch.einsum("bihd,hdp->bihp", q, w_e)  # W_e^T q_i per head
        logit = (torch.einsum("bihd,bjhd->bijh", q, k) + torch.einsum("bihp,bijp->bijh", q_e, e)) / d ** 0.5
        logit = logit.masked_fill(~mask[:, None, :, None], float("-inf"))
        alpha = torch.softmax(logit, dim=2)
        alpha = torch.where(mask[:, :, None, None], alpha, torch.zeros((), dtype=alpha.dtype))
        alpha = F.dropout(alpha, p=self.dropout, training=self.training)
        msg_e = torch.einsum("bijh,bijp->bihp", alpha, e)  # sum_j a_ij e_ij per head, then W_e
        msg = torch.einsum("bijh,bjhd->bihd", alpha, v) + torch.einsum("bihp,hdp->bihd", msg_e, w_e)
        out = torch.tanh(self.norm(self.lin_o(msg.reshape(b, n, hc)) + root))
        return out * mask.unsqueeze(-1).to(out.dtype)
