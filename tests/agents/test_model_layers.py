"""The fused dense layers (agents/dense_gat_layers.py, agents/relation_layers.py) behind
``GraphAssemblyNetwork.forward_dense``: the same values, gradients and dropout draws as the unfused path kept in
tests/_support/model_reference.py, on flat and frames3d graphs, for every block kind."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from model_reference import reference_forward_dense
from toys import toy_assemblies

from agents.dense_gat_layers import thin_linear
from agents.features import FeatureConfig
from agents.graph_data import AssemblyTensors, collate
from agents.model import GraphAssemblyNetwork, network_config
from agents.relation_layers import PairEncoder
from asp_gym.assembly3d import Assembly3D, Part3D
from asp_gym.parts import PartType

FLAT_STATES = [(0, 0), (0, 0b011), (1, 0), (1, 0b100), (2, 0b0101), (3, 0b1111), (3, 0b0010)]
CONFIGS = [("relational", {}), ("thesis", {}), ("relational", {"state_blocks": 1, "relation_heads": 3}),
           ("thesis", {"heads": 2, "state_blocks": 2}), ("relational", {"norm": "layer", "heads": 2}),
           ("thesis", {"part_blocks": 2, "norm": "none"})]


def _frames3d_assemblies() -> list[Assembly3D]:
    post = [Part3D(PartType.POST, x, 0.0, 50.0, (0, 1, 0)) for x in (500.0, 600.0)]
    return [Assembly3D([*post, Part3D(PartType.MEDIUM_PROFILE, 550, 0, 110)]), Assembly3D(post)]


def _batch(level: str, features: FeatureConfig):
    if level == "flat":
        asms, states = toy_assemblies(), FLAT_STATES
    else:
        asms, states = _frames3d_assemblies(), [(0, 0), (0, 0b001), (0, 0b011), (1, 0), (1, 0b10)]
    ts = [AssemblyTensors.from_assembly(a) for a in asms]
    b = collate(ts, [g for g, _ in states], [s for _, s in states], features=features)
    for f in ("x_surface", "relation", "x_part"):  # float64: instance norms amplify float32 rounding
        setattr(b, f, getattr(b, f).double())
    return b


def _network(level: str, variant: str, changes: dict) -> GraphAssemblyNetwork:
    cfg = network_config(variant, **changes)
    if level == "frames3d":
        cfg = dataclasses.replace(cfg, features=dataclasses.replace(cfg.features, level="frames3d"))
    torch.manual_seed(0)
    return GraphAssemblyNetwork(cfg).double()


def _run(model, forward, b, seed: int):
    """Logits and parameter gradients of a weighted sum of the real parts' logits, dropout seeded."""
    model.zero_grad(set_to_none=True)
    torch.manual_seed(seed)
    y = forward(model, b)[b.part_mask]
    (y * torch.linspace(-1.0, 2.0, y.numel(), dtype=y.dtype)).sum().backward()
    return y.detach(), {n: p.grad.clone() for n, p in model.named_parameters() if p.grad is not None}


@pytest.mark.parametrize("level", ["flat", "frames3d"])
@pytest.mark.parametrize("variant,changes", CONFIGS)
@pytest.mark.parametrize("training", [False, True], ids=["eval", "train"])
def test_the_fused_path_computes_what_the_reference_does(level, variant, changes, training):
    """Eval and train mode (dropout 0.02 on every attention; the same seed must give the same masks)."""
    model = _network(level, variant, changes).train(training)
    b = _batch(level, model.config.features)
    y_ref, g_ref = _run(model, reference_forward_dense, b, seed=3)
    y_new, g_new = _run(model, lambda m, bb: m.forward_dense(bb), b, seed=3)
    torch.testing.assert_close(y_new, y_ref, atol=1e-10, rtol=1e-10)
    assert g_new.keys() == g_ref.keys() and len(g_ref) == len(list(model.parameters()))
    for name in g_ref:
        torch.testing.assert_close(g_new[name], g_ref[name], atol=1e-10, rtol=1e-8, msg=name)


def test_training_mode_draws_dropout_like_the_reference():
    """A different seed changes the output (dropout is live), the same seed reproduces the reference's."""
    model = _network("flat", "relational", {"dropout": 0.3}).train()
    b = _batch("flat", model.config.features)
    a, _ = _run(model, lambda m, bb: m.forward_dense(bb), b, seed=1)
    r, _ = _run(model, reference_forward_dense, b, seed=1)
    c, _ = _run(model, lambda m, bb: m.forward_dense(bb), b, seed=2)
    torch.testing.assert_close(a, r, atol=1e-10, rtol=1e-10)
    assert (a - c).abs().max() > 1e-3


def test_float32_stays_as_close_to_exact_as_the_reference():
    """In float32 both paths round differently (the attention logit is one matrix-vector product); both stay
    within float32 rounding, amplified by instance norms over near-constant features, of the float64 values."""
    model = _network("flat", "relational", {}).eval()
    b64 = _batch("flat", model.config.features)
    with torch.no_grad():
        exact = model.forward_dense(b64)
        model.float()
        b32 = dataclasses.replace(b64, **{f: getattr(b64, f).float() for f in ("x_surface", "relation", "x_part")})
        new, ref = model.forward_dense(b32), reference_forward_dense(model, b32)
    m = b64.part_mask
    for y in (new, ref):
        torch.testing.assert_close(y[m].double(), exact[m], atol=1e-4, rtol=1e-4)


def test_thin_linear_is_a_linear_map_with_its_gradients():
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(3, 4, 4, 5, dtype=torch.float64, generator=gen, requires_grad=True)
    w = torch.randn(7, 5, dtype=torch.float64, generator=gen, requires_grad=True)
    y = thin_linear(x, w)
    assert y.shape == (3, 4, 4, 7) and y._base is None  # a fresh tensor, safe to change in place
    torch.testing.assert_close(y, x @ w.t())
    assert torch.autograd.gradcheck(thin_linear, (x, w))
    with torch.no_grad():
        torch.testing.assert_close(thin_linear(x, w), x @ w.t())


def test_pair_features_are_the_mean_over_surface_pairs_and_zero_for_padding():
    """Two parts of 1 and 2 surfaces and a padded slot: e_pq is the mean of the pair MLP over the surface pairs."""
    torch.manual_seed(0)
    enc = PairEncoder(3, 4, edge_dim=2).double()
    h = torch.randn(1, 4, 3, dtype=torch.float64)
    rel = torch.randn(1, 4, 4, 2, dtype=torch.float64)
    owner = torch.tensor([[0, 1, 1, 0]])
    mask = torch.tensor([[True, True, True, False]])
    out = enc(h, rel, owner, mask, num_parts=3)
    phi = enc.lin_out(torch.tanh(enc.lin_s(h).unsqueeze(2) + enc.lin_t(h).unsqueeze(1) + enc.lin_r(rel)))[0]
    torch.testing.assert_close(out[0, 0, 1], phi[0, 1:3].mean(0))
    torch.testing.assert_close(out[0, 1, 1], phi[1:3, 1:3].reshape(4, 4).mean(0))
    torch.testing.assert_close(out[0, 1, 0], phi[1:3, 0].mean(0))
    assert torch.all(out[0, 2] == 0) and torch.all(out[0, :, 2] == 0)
