"""PyG's ``GATv2Conv`` and ``InstanceNorm`` in dense form, for the Graph Assembly Network's fast path
(:meth:`agents.model.GraphAssemblyNetwork.forward_dense`): complete surface graphs with self loops, the
bipartite surface -> owning part pooling, and the per-graph norm over padded nodes. Each function takes the
PyG module whose parameters it uses, so the two paths share one set of weights.

The attention logit ``a^T LeakyReLU(W_l h_j + W_r h_i + W_e r_ij)`` is built in place on the edge projection
and, with one head, reduced by a matrix-vector product: no temporaries of the (G, M, M, C) pre-activation
beyond the one tensor the backward pass needs.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch_geometric.nn import GATv2Conv
from torch_geometric.nn.norm import InstanceNorm

__all__ = ["dense_gatv2", "dense_gatv2_flagged", "dense_pool", "dense_norm", "dropout_noise", "thin_linear"]


def dense_gatv2(conv: GATv2Conv, x: Tensor, rel: Tensor, mask: Tensor, training: bool,
                noise: Tensor | None = None) -> Tensor:
    """GATv2Conv on complete graphs with self loops. x (G, M, F), rel (G, M, M, E) (``[g, i, j]`` for the
    edge j -> i), mask (G, M) -> (G, M, C).

    :param noise: optional (G, M, M, H) dropout mask to multiply the attention by (:func:`dropout_noise`)
        instead of drawing one.
    """
    h, c = conv.heads, conv.out_channels
    g, m, _ = x.shape
    xl = conv.lin_l(x)  # (G, M, H*C)
    s = _edge_projection(conv, rel).add_(xl.unsqueeze(1)).add_(conv.lin_r(x).unsqueeze(2))  # (G, i, j, H*C)
    logit = _attention_logit(conv, F.leaky_relu(s, conv.negative_slope, inplace=True))  # (G, i, j, H)
    alpha = torch.softmax(logit.masked_fill(~mask[:, None, :, None], float("-inf")), dim=2)
    alpha = F.dropout(alpha, p=conv.dropout, training=training) if noise is None else alpha * noise
    return _aggregate(alpha, xl.view(g, m, h, c)) + conv.bias


def dense_gatv2_flagged(conv: GATv2Conv, h: Tensor, rel: Tensor, mask: Tensor, gi: Tensor, flag: Tensor,
                        training: bool) -> Tensor:
    """GATv2Conv on ``[h, flag]`` node inputs where ``h`` is shared by the states of an assembly.

    h (G, M, F) per assembly, rel (G, M, M, E), mask (G, M), gi (B,) assembly of each state, flag (B, M) the
    per-state last input channel. Returns (B, M, C), equal to ``dense_gatv2(conv, cat([h[gi], flag]), ...)``:
    the attention logits are computed per assembly for the four (flag_i, flag_j) combinations, so the
    (M, M, C) work is shared by all states.
    """
    hh, c = conv.heads, conv.out_channels
    g, m, _ = h.shape
    zero = torch.zeros(g, m, 1, dtype=h.dtype)
    xl = conv.lin_l(torch.cat([h, zero], dim=-1)).view(g, m, hh, c)
    xr = conv.lin_r(torch.cat([h, zero], dim=-1)).view(g, m, hh, c)
    u = conv.lin_l.weight[:, -1].view(hh, c)  # flag column of the source projection
    v = conv.lin_r.weight[:, -1].view(hh, c)  # flag column of the target projection
    base = _edge_projection(conv, rel).add_(xl.view(g, 1, m, hh * c)).add_(xr.view(g, m, 1, hh * c))
    table = torch.stack([
        _attention_logit(conv, F.leaky_relu(base + (fi * v + fj * u).view(hh * c), conv.negative_slope))
        for fi in (0.0, 1.0) for fj in (0.0, 1.0)
    ], dim=0)  # (4, G, i, j, H), index 2 * f_i + f_j
    code = 2 * flag.unsqueeze(2).long() + flag.unsqueeze(1).long()  # (B, i, j)
    logit = table[:, gi].gather(0, code.unsqueeze(0).unsqueeze(-1).expand(1, -1, -1, -1, hh))[0]  # (B, i, j, H)
    logit = logit.masked_fill(~mask[gi][:, None, :, None], float("-inf"))
    alpha = torch.softmax(logit, dim=2)
    alpha = F.dropout(alpha, p=conv.dropout, training=training)
    src = xl[gi] + flag[..., None, None] * u  # (B, j, H, C)
    return _aggregate(alpha, src) + conv.bias


def dense_pool(conv: GATv2Conv, xl: Tensor, x_part: Tensor, owner: Tensor, smask: Tensor,
               training: bool) -> Tensor:
    """Bipartite GATv2Conv surface -> owning part.

    xl (B, M, H*C) = lin_l(surface embeddings), x_part (B, N, F), owner (B, M), smask (B, M) -> (B, N, C).
    """
    h, c = conv.heads, conv.out_channels
    b, m, _ = xl.shape
    n = x_part.shape[1]
    xr = conv.lin_r(x_part)  # (B, N, H*C)
    s = xr.gather(1, owner.unsqueeze(-1).expand(b, m, h * c)).add_(xl)
    logit = _attention_logit(conv, F.leaky_relu(s, conv.negative_slope, inplace=True))  # (B, M, H)
    member = (owner.unsqueeze(1) == torch.arange(n).view(1, n, 1)) & smask.unsqueeze(1)  # (B, N, M)
    logit = logit.unsqueeze(1).masked_fill(~member.unsqueeze(-1), float("-inf"))  # (B, N, M, H)
    alpha = torch.softmax(logit, dim=2)
    alpha = torch.where(member.unsqueeze(-1), alpha, torch.zeros((), dtype=alpha.dtype))
    alpha = F.dropout(alpha, p=conv.dropout, training=training)
    return _aggregate(alpha, xl.view(b, m, h, c)) + conv.bias


def dropout_noise(shape: tuple[int, ...], p: float, training: bool, dtype: torch.dtype) -> Tensor | None:
    """The mask that ``F.dropout(x, p, training)`` multiplies a contiguous ``x`` of ``shape`` by, from the same
    draws of torch's default generator, or None where it leaves ``x`` unchanged (eval, ``p == 0``, empty).
    Lets a caller draw the mask of a whole batch and apply slices of it to parts of the batch."""
    if not training or p == 0.0 or not all(shape):
        return None
    if p == 1.0:
        return torch.zeros(shape, dtype=dtype)
    return torch.empty(shape, dtype=dtype).bernoulli_(1.0 - p).div_(1.0 - p)


def dense_norm(norm: nn.Module, x: Tensor, mask: Tensor) -> Tensor:
    """The block norm on padded (G, M, C) nodes: per-graph instance norm over the masked nodes (as PyG's
    ``InstanceNorm``, biased variance), or a per-node norm; padding is zeroed."""
    m = mask.unsqueeze(-1).to(x.dtype)
    if not isinstance(norm, InstanceNorm):
        return norm(x) * m
    cnt = m.sum(1, keepdim=True).clamp(min=1.0)
    mean = (x * m).sum(1, keepdim=True) / cnt
    xc = (x - mean) * m
    var = (xc * xc).sum(1, keepdim=True) / cnt
    out = xc / torch.sqrt(var + norm.eps)
    if norm.weight is not None:
        out = out * norm.weight + norm.bias
    return out * m


def _edge_projection(conv: GATv2Conv, rel: Tensor) -> Tensor:
    """``W_e r`` (..., H*C), a fresh tensor that is no view (the callers add to it in place; in-place changes of
    a view would make autograd copy the whole gradient)."""
    return thin_linear(rel, conv.lin_edge.weight)


class _ThinLinear(torch.autograd.Function):
    """``x W^T`` for a thin ``x`` (few input features, many rows), whose weight gradient is computed as
    ``(x^T g)^T``: the same sums as autograd's ``g^T x``, which MKL runs 4-5x slower for this shape
    (measured: 16,464 rows, 5 -> 94: 2.0 ms against 0.43 ms on one core)."""

    @staticmethod
    def forward(ctx, x: Tensor, weight: Tensor) -> Tensor:
        ctx.save_for_backward(x, weight)
        return F.linear(x, weight)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor | None, Tensor | None]:
        x, weight = ctx.saved_tensors
        g = grad.reshape(-1, grad.shape[-1])
        grad_x = (g @ weight).view(x.shape) if ctx.needs_input_grad[0] else None
        grad_w = (x.reshape(-1, x.shape[-1]).t() @ g).t() if ctx.needs_input_grad[1] else None
        return grad_x, grad_w


def thin_linear(x: Tensor, weight: Tensor) -> Tensor:
    """``F.linear(x, weight)`` without bias, for inputs with few features (edge attributes): same values, a
    faster weight gradient. x (..., E), weight (C, E) -> (..., C), a fresh tensor."""
    if not (torch.is_grad_enabled() and (x.requires_grad or weight.requires_grad)):
        return F.linear(x, weight)
    return _ThinLinear.apply(x, weight)


def _attention_logit(conv: GATv2Conv, act: Tensor) -> Tensor:
    """``a^T act`` per head: act (..., H*C) -> (..., H)."""
    h, c = conv.heads, conv.out_channels
    if h == 1:
        return torch.mv(act.reshape(-1, c), conv.att.view(c)).view(*act.shape[:-1], 1)
    return (act.view(*act.shape[:-1], h, c) * conv.att.view(h, c)).sum(-1)


def _aggregate(alpha: Tensor, src: Tensor) -> Tensor:
    """``mean_h sum_j alpha[b, i, j, h] src[b, j, h]``: alpha (B, I, J, H), src (B, J, H, C) -> (B, I, C)."""
    if alpha.shape[-1] == 1:
        return torch.bmm(alpha.squeeze(-1), src.squeeze(2))
    return torch.einsum("bijh,bjhc->bihc", alpha, src).mean(2)
