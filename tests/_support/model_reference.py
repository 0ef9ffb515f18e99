"""The dense forward path of the Graph Assembly Network as it was before the fused layers (session 10,
issue 23), kept verbatim as a reference: the tests hold :meth:`GraphAssemblyNetwork.embed_dense
<agents.model.GraphAssemblyNetwork.embed_dense>` to it, in values, gradients and the dropout random stream.

:func:`reference_embed_dense` computes with a network's own parameters, so one model serves both paths.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor
from torch_geometric.nn.norm import InstanceNorm

__all__ = ["reference_embed_dense", "reference_forward_dense", "reference_shared_surfaces"]


def reference_shared_surfaces(model, b) -> Tensor:
    """(G, Ms, C): the state-independent surface blocks."""
    h = b.x_surface
    for conv, norm in zip(model.surface_convs[: model.first_state_block],
                          model.surface_norms[: model.first_state_block], strict=True):
        h = torch.tanh(_dense_norm(norm, _dense_gatv2(conv, h, b.relation, b.surface_mask, model.training),
                                   b.surface_mask))
    return h


def reference_embed_dense(model, b, shared: Tensor | None = None) -> Tensor:
    """(B, Np, C) part embeddings, as ``GraphAssemblyNetwork.embed_dense`` computed them."""
    gi = b.graph_index
    if shared is None:
        shared = reference_shared_surfaces(model, b)
    h = shared
    per_state = model.first_state_block < len(model.surface_convs)
    if per_state:
        owner = b.surface_part[gi]
        smask = b.surface_mask[gi]
        flag_s = b.flags.gather(1, owner) * smask
        blocks = list(zip(model.surface_convs[model.first_state_block:],
                          model.surface_norms[model.first_state_block:], strict=True))
        conv, norm = blocks[0]
        h = _dense_gatv2_flagged(conv, h, b.relation, b.surface_mask, gi, flag_s, model.training)
        h = torch.tanh(_dense_norm(norm, h, smask))
        rel = b.relation[gi] if len(blocks) > 1 else None
        for conv, norm in blocks[1:]:
            h = torch.cat([h, flag_s.unsqueeze(-1)], dim=-1)
            h = torch.tanh(_dense_norm(norm, _dense_gatv2(conv, h, rel, smask, model.training), smask))
    owner = b.surface_part[gi]
    smask_b = b.surface_mask[gi]
    hp = b.x_part
    for conv, norm in zip(model.part_convs, model.part_norms, strict=True):
        xl = conv.lin_l(h)
        if not per_state:
            xl = xl[gi]
        hp = torch.tanh(_dense_norm(norm, _dense_pool(conv, xl, hp, owner, smask_b, model.training), b.part_mask))
    if model.relation:
        e = _pair(model.pair, shared, b.relation, b.surface_part, b.surface_mask, hp.shape[1])[gi]
        x = hp
        for layer in model.relation:
            x = _relation(layer, torch.cat([x, b.flags.unsqueeze(-1)], dim=-1), e, b.part_mask)
        hp = x
    return hp


def reference_forward_dense(model, b, shared: Tensor | None = None) -> Tensor:
    """(B, Np) logits."""
    return model.head(reference_embed_dense(model, b, shared)).squeeze(-1)


def _pair(enc, h: Tensor, rel: Tensor, owner: Tensor, mask: Tensor, num_parts: int) -> Tensor:
    phi = torch.tanh(enc.lin_s(h).unsqueeze(2) + enc.lin_t(h).unsqueeze(1) + enc.lin_r(rel))
    phi = enc.lin_out(phi)  # (G, s, t, P)
    one = F.one_hot(owner.clamp(min=0), num_parts).to(h.dtype) * mask.unsqueeze(-1).to(h.dtype)  # (G, M, N)
    total = torch.einsum("gsp,gstk,gtq->gpqk", one, phi, one)
    count = torch.einsum("gsp,gtq->gpq", one, one).clamp(min=1.0)
    return total / count.unsqueeze(-1)


def _relation(layer, x: Tensor, e: Tensor, mask: Tensor) -> Tensor:
    b, n, _ = x.shape
    h, d = layer.heads, layer.dim
    q = layer.lin_q(x).view(b, n, h, d)
    k = layer.lin_k(x).view(b, n, h, d)
    v = layer.lin_v(x).view(b, n, h, d)
    ee = layer.lin_e(e).view(b, n, n, h, d)
    logit = (torch.einsum("bihd,bjhd->bijh", q, k) + (q.unsqueeze(2) * ee).sum(-1)) / d ** 0.5
    logit = logit.masked_fill(~mask[:, None, :, None], float("-inf"))
    alpha = torch.softmax(logit, dim=2)
    alpha = torch.where(mask[:, :, None, None], alpha, torch.zeros((), dtype=alpha.dtype))
    alpha = F.dropout(alpha, p=layer.dropout, training=layer.training)
    msg = (torch.einsum("bijh,bjhd->bihd", alpha, v) + (alpha.unsqueeze(-1) * ee).sum(2)).reshape(b, n, h * d)
    out = torch.tanh(layer.norm(layer.lin_o(msg) + layer.lin_s(x)))
    return out * mask.unsqueeze(-1).to(out.dtype)


def _dense_gatv2(conv, x: Tensor, rel: Tensor, mask: Tensor, training: bool) -> Tensor:
    h, c = conv.heads, conv.out_channels
    g, m, _ = x.shape
    xl = conv.lin_l(x).view(g, m, h, c)
    xr = conv.lin_r(x).view(g, m, h, c)
    s = xl.unsqueeze(1) + xr.unsqueeze(2) + conv.lin_edge(rel).view(g, m, m, h, c)
    logit = (F.leaky_relu(s, conv.negative_slope) * conv.att.view(h, c)).sum(-1)
    logit = logit.masked_fill(~mask[:, None, :, None], float("-inf"))
    alpha = torch.softmax(logit, dim=2)
    alpha = F.dropout(alpha, p=conv.dropout, training=training)
    out = torch.einsum("gijh,gjhc->gihc", alpha, xl).mean(2)
    return out + conv.bias


def _dense_gatv2_flagged(conv, h: Tensor, rel: Tensor, mask: Tensor, gi: Tensor, flag: Tensor,
                         training: bool) -> Tensor:
    hh, c = conv.heads, conv.out_channels
    g, m, _ = h.shape
    zero = torch.zeros(g, m, 1, dtype=h.dtype)
    xl = conv.lin_l(torch.cat([h, zero], dim=-1)).view(g, m, hh, c)
    xr = conv.lin_r(torch.cat([h, zero], dim=-1)).view(g, m, hh, c)
    u = conv.lin_l.weight[:, -1].view(hh, c)
    v = conv.lin_r.weight[:, -1].view(hh, c)
    att = conv.att.view(hh, c)
    base = xl.unsqueeze(1) + xr.unsqueeze(2) + conv.lin_edge(rel).view(g, m, m, hh, c)
    table = torch.stack([
        (F.leaky_relu(base + fi * v + fj * u, conv.negative_slope) * att).sum(-1)
        for fi in (0.0, 1.0) for fj in (0.0, 1.0)
    ], dim=0)
    fi = flag.unsqueeze(2).long()
    fj = flag.unsqueeze(1).long()
    code = (2 * fi + fj)
    logit = table[:, gi].gather(0, code.unsqueeze(0).unsqueeze(-1).expand(1, -1, -1, -1, hh))[0]
    logit = logit.masked_fill(~mask[gi][:, None, :, None], float("-inf"))
    alpha = torch.softmax(logit, dim=2)
    alpha = F.dropout(alpha, p=conv.dropout, training=training)
    src = xl[gi] + flag[..., None, None] * u
    out = torch.einsum("bijh,bjhc->bihc", alpha, src).mean(2)
    return out + conv.bias


def _dense_pool(conv, xl: Tensor, x_part: Tensor, owner: Tensor, smask: Tensor, training: bool) -> Tensor:
    h, c = conv.heads, conv.out_channels
    b, m, _ = xl.shape
    n = x_part.shape[1]
    xl = xl.view(b, m, h, c)
    xr = conv.lin_r(x_part).view(b, n, h, c)
    xr_own = xr.gather(1, owner[:, :, None, None].expand(b, m, h, c))
    logit = (F.leaky_relu(xl + xr_own, conv.negative_slope) * conv.att.view(h, c)).sum(-1)
    member = (owner.unsqueeze(1) == torch.arange(n).view(1, n, 1)) & smask.unsqueeze(1)
    logit = logit.unsqueeze(1).masked_fill(~member.unsqueeze(-1), float("-inf"))
    alpha = torch.softmax(logit, dim=2)
    alpha = torch.where(member.unsqueeze(-1), alpha, torch.zeros((), dtype=alpha.dtype))
    alpha = F.dropout(alpha, p=conv.dropout, training=training)
    out = torch.einsum("bnmh,bmhc->bnhc", alpha, xl).mean(2)
    return out + conv.bias


def _dense_norm(norm, x: Tensor, mask: Tensor) -> Tensor:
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
