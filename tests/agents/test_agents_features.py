"""Node input features: positional encodings, FeatureConfig sizes, and the units in which the network
reads the metres of asp_gym.geometry."""

import math

import numpy as np
import pytest
import torch
from toys import toy_assemblies

from agents.features import FeatureConfig, sinusoidal_encoding
from asp_gym import AssemblyGraph


def test_positional_encoding_values():
    pe = sinusoidal_encoding([0, 1, 5], 16)
    assert pe.shape == (3, 16)
    np.testing.assert_allclose(pe[0, 0::2], 0.0)
    np.testing.assert_allclose(pe[0, 1::2], 1.0)
    assert float(pe[1, 0]) == pytest.approx(math.sin(1.0))
    assert float(pe[1, 1]) == pytest.approx(math.cos(1.0))
    w1 = 1.0 / 10000 ** (2 / 16)
    assert float(pe[2, 2]) == pytest.approx(math.sin(5 * w1), abs=1e-6)
    assert float(pe[2, 3]) == pytest.approx(math.cos(5 * w1), abs=1e-6)
    w7 = 1.0 / 10000 ** (14 / 16)
    assert float(pe[2, 15]) == pytest.approx(math.cos(5 * w7), abs=1e-6)
    with pytest.raises(ValueError):
        sinusoidal_encoding([1], 15)


def test_feature_config_sizes_and_validation():
    thesis = FeatureConfig()
    assert (thesis.part_dim, thesis.surface_dim, thesis.edge_dim) == (1 + 1 + 16, 1 + 16, 1)
    assert not thesis.stochastic
    no_ids = FeatureConfig(pe_mode="none")
    assert (no_ids.part_dim, no_ids.surface_dim) == (2, 1)
    geo = FeatureConfig(workspace=True, contact=True)
    assert (geo.part_dim, geo.surface_dim, geo.edge_dim) == (18 + 3, 17 + 4, 1 + 4)
    assert FeatureConfig(pe_mode="random").stochastic and FeatureConfig(permute_surfaces=True).stochastic
    with pytest.raises(ValueError, match="pe_mode"):
        FeatureConfig(pe_mode="learned")
    with pytest.raises(ValueError, match="pe_dim"):
        FeatureConfig(pe_dim=15)
    for removed in ({"type_encoding": "onehot"}, {"relation_scale": 0.1}):  # options removed in the refactor
        with pytest.raises(TypeError):
            FeatureConfig(**removed)


def test_unit_fields_are_checked():
    with pytest.raises(ValueError, match="FeatureConfig.relation_unit_m"):
        FeatureConfig(relation_unit_m=0.0)
    with pytest.raises(ValueError, match="FeatureConfig.contact_unit_m"):
        FeatureConfig(contact_unit_m=-1.0)
    assert FeatureConfig().to_dict()["relation_unit_m"] == 0.01  # saved with a network's config


def test_inputs_in_the_config_units():
    """The default units feed the numbers the models were trained on: the relation distances and contact
    lengths in cm (the codes 1 / -1, the diagonal 0 and ``facing`` unchanged), the workspace in m."""
    a = toy_assemblies()[2]
    g = AssemblyGraph.from_assembly(a)
    rel_m, part = torch.tensor(g.relation), torch.tensor(g.surface_part)
    cfg = FeatureConfig()
    rel = cfg.relation_input(rel_m, part)
    same = part[:, None] == part[None, :]
    assert torch.equal(rel[same], rel_m[same]) and torch.equal(rel[rel_m < 0], rel_m[rel_m < 0])
    dist = ~same & (rel_m >= 0)
    torch.testing.assert_close(rel[dist], rel_m[dist] * 100.0, rtol=0, atol=1e-5)
    assert set(np.round(rel[dist].numpy(), 4)) >= {2.0}  # the profiles stacked 2 cm apart
    # a 1 m distance between two parts stays a distance (100 cm), not the same-part code
    one = torch.tensor([[0.0, 1.0], [1.0, 0.0]])
    torch.testing.assert_close(cfg.relation_input(one, torch.tensor([0, 1])), one * 100.0)
    torch.testing.assert_close(cfg.relation_input(one, torch.tensor([0, 0])), one)
    # batched and padded (the RL extractor's layout): padding stays zero
    batch = torch.zeros(2, 6, 6)
    batch[0, :2, :2] = one
    torch.testing.assert_close(cfg.relation_input(batch, torch.tensor([[0, 1, 0, 0, 0, 0]] * 2))[0, :2, :2], one * 100)
    contact = torch.tensor([[1.0, 0.18, -0.09, 0.09]])
    torch.testing.assert_close(cfg.contact_input(contact), torch.tensor([[1.0, 18.0, -9.0, 9.0]]))
    sws = torch.tensor([[0.0, 1.0, 0.5, -0.25]])
    torch.testing.assert_close(cfg.surface_workspace_input(sws), sws)
    in_dm = FeatureConfig(workspace_unit_m=0.1, relation_unit_m=1.0)
    torch.testing.assert_close(in_dm.surface_workspace_input(sws), torch.tensor([[0.0, 1.0, 5.0, -2.5]]))
    torch.testing.assert_close(in_dm.part_workspace_input(torch.tensor([[0.5, 0.3, 0.4]])),
                               torch.tensor([[5.0, 3.0, 4.0]]))
    assert torch.equal(in_dm.relation_input(rel_m, part), rel_m)
