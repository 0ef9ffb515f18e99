"""The Graph Assembly Network: size, named configurations, dense/sparse agreement, permutation behaviour,
state dependence."""

import dataclasses

import pytest
import torch
from torch_geometric.data import Batch
from toys import toy_assemblies

from agents.features import FeatureConfig
from agents.graph_data import SS_EDGE, AssemblyTensors, assembly_to_heterodata, collate
from agents.model import VARIANTS, GraphAssemblyNetwork, NetworkConfig, network_config, pooled_latent

STATES = [(0, 0), (0, 0b011), (1, 0), (1, 0b100), (2, 0b0101), (3, 0b1111)]


def net(variant: str = "thesis", **changes) -> GraphAssemblyNetwork:
    """A network of a named configuration; FeatureConfig fields may be given next to NetworkConfig ones."""
    feature_names = {f.name for f in dataclasses.fields(FeatureConfig)}
    feats = {k: changes.pop(k) for k in list(changes) if k in feature_names}
    cfg = network_config(variant, **changes)
    if feats:
        cfg = dataclasses.replace(cfg, features=dataclasses.replace(cfg.features, **feats))
    return GraphAssemblyNetwork(cfg)


def _double(db, hb=None):
    """float64 copies (instance norms amplify float32 rounding where a graph's features barely vary)."""
    for f in ("x_surface", "relation", "x_part"):
        setattr(db, f, getattr(db, f).double())
    if hb is not None:
        for key in ("part", "surface"):
            hb[key].x = hb[key].x.double()
        hb[SS_EDGE].edge_attr = hb[SS_EDGE].edge_attr.double()
    return db, hb


def _both(model):
    asms = toy_assemblies()
    ts = [AssemblyTensors.from_assembly(a) for a in asms]
    gi = [g for g, _ in STATES]
    st = [s for _, s in STATES]
    feats = model.config.features
    db = collate(ts, gi, st, features=feats)
    hb = Batch.from_data_list([assembly_to_heterodata(asms[g], s, feats) for g, s in STATES])
    return _double(db, hb)


def test_thesis_parameter_count():
    m = GraphAssemblyNetwork()
    assert m.num_parameters() == 51_701  # thesis: "51.7K trainable parameters"
    assert m.config == network_config("thesis") == NetworkConfig() and m.config.variant == "thesis"
    assert len(m.surface_convs) == 3 and len(m.part_convs) == 1 and len(m.relation) == 0
    conv = m.surface_convs[0]
    assert conv.negative_slope == 0.15 and conv.dropout == 0.02 and not conv.add_self_loops
    assert m.surface_convs[0].out_channels == 94


def test_relational_sizes():
    m = GraphAssemblyNetwork(network_config("relational"))
    assert m.config.variant == "relational" and network_config() == m.config  # the default variant
    assert len(m.relation) == 3 and m.num_parameters() == 203_309
    assert m.config.features.contact and m.config.features.workspace
    arch_only = net("relational", contact=False, workspace=False)
    assert arch_only.num_parameters() == 201_019 and arch_only.config.variant == "custom"


@pytest.mark.parametrize("variant,kw", [
    ("thesis", {}), ("relational", {}), ("relational", {"state_blocks": 3}), ("thesis", {"heads": 2}),
    ("thesis", {"part_blocks": 2}), ("thesis", {"pe_mode": "none", "hidden_channels": 16}),
    ("relational", {"state_blocks": 1, "workspace": True, "relation_heads": 3}),
    ("relational", {"contact": True, "workspace": False}), ("thesis", {"contact": True, "heads": 2}),
    ("thesis", {"norm": "layer"}), ("relational", {"norm": "none", "relation_layers": 1}),
    ("thesis", {"state_blocks": 1}),
])
def test_dense_path_matches_pyg_path(variant, kw):
    torch.manual_seed(0)
    m = net(variant, **kw).double().eval()
    db, hb = _both(m)
    with torch.no_grad():
        dense = m.forward_dense(db)[db.part_mask]
        sparse = m(hb)
        torch.testing.assert_close(dense, sparse, atol=1e-9, rtol=1e-9)
        torch.testing.assert_close(pooled_latent(m, db), pooled_latent(m, hb), atol=1e-9, rtol=1e-9)
        probs = m.predict_dense(db)
    assert pooled_latent(m, db).shape == (len(STATES), m.config.hidden_channels)
    assert torch.all(probs[~db.part_mask] == 0)
    torch.testing.assert_close(probs[db.part_mask], torch.sigmoid(dense))


def test_permutation_equivariance_without_ids():
    """Without id encodings the network is equivariant to renumbering parts and surfaces."""
    torch.manual_seed(1)
    m = net("relational", pe_mode="none").double().eval()
    a = AssemblyTensors.from_assembly(toy_assemblies()[3])
    pp = torch.tensor([2, 0, 3, 1])  # new part k is old part pp[k]
    inv = torch.argsort(pp)
    sp = torch.randperm(a.num_surfaces, generator=torch.Generator().manual_seed(0))
    b = AssemblyTensors(a.part_type[pp], a.surface_type[sp], inv[a.surface_part[sp]], a.relation[sp][:, sp],
                        a.workspace_m[pp], a.surface_workspace_m[sp], a.contact_m[sp][:, sp])
    state = 0b0101
    state_b = sum(1 << k for k in range(4) if (state >> int(pp[k])) & 1)
    with torch.no_grad():
        ya = m.forward_dense(_double(collate([a], [0], [state], features=m.config.features))[0])[0]
        yb = m.forward_dense(_double(collate([b], [0], [state_b], features=m.config.features))[0])[0]
    torch.testing.assert_close(yb, ya[pp], atol=1e-9, rtol=1e-9)


@pytest.mark.parametrize("variant,kw,first_state", [("thesis", {}, 3), ("relational", {}, 3),
                                                     ("relational", {"state_blocks": 1}, 2),
                                                     ("thesis", {"state_blocks": 2}, 1)])
def test_state_dependence(variant, kw, first_state):
    torch.manual_seed(0)
    a = AssemblyTensors.from_assembly(toy_assemblies()[2])
    m = net(variant, **kw).eval()
    assert m.first_state_block == first_state
    with torch.no_grad():
        db = collate([a, a], [0, 1], [0, 0b0110], features=m.config.features)
        s = m.shared_surfaces(db)
        assert torch.equal(s[0], s[1])  # the shared surface blocks never see the state
        h = m.embed_dense(db)
        # part 0 is unplaced in both states; its embedding still depends on the other parts' flags
        # (thesis: only through the part-level instance norm statistics)
        assert not torch.allclose(h[0, 0], h[1, 0])


def test_config_validation_and_roundtrip():
    cfg = dataclasses.replace(network_config("relational", state_blocks=2, hidden_channels=32),
                              features=FeatureConfig(pe_mode="random", workspace=True))
    assert NetworkConfig.from_dict(cfg.to_dict()) == cfg and cfg.variant == "custom"
    for name in VARIANTS:
        assert NetworkConfig.from_dict(network_config(name).to_dict()).variant == name
    assert network_config("thesis", state_blocks=1).state_blocks == 1  # any variant can change any field
    nested = network_config("relational", features={"pe_mode": "random"})  # a dict changes the variant's features
    assert nested.features == dataclasses.replace(network_config("relational").features, pe_mode="random")
    with pytest.raises(ValueError, match=r"^network_config: unknown option 'hidden' \(did you mean "
                                         r"'hidden_channels'\?\); the options are the fields of NetworkConfig"):
        network_config("thesis", hidden=8)
    with pytest.raises(ValueError, match=r"^network_config, features: unknown option 'contacts'"):
        network_config("thesis", features={"contacts": True})
    with pytest.raises(ValueError, match="variant"):
        network_config("original")  # a name no release had
    with pytest.raises(ValueError, match="state_blocks"):
        NetworkConfig(surface_blocks=2, state_blocks=3)
    with pytest.raises(ValueError, match="norm"):
        NetworkConfig(norm="batch")
    with pytest.raises(ValueError, match="relation_heads"):
        NetworkConfig(relation_layers=1, hidden_channels=4, relation_heads=8)
    with pytest.raises(ValueError, match="bogus"):
        NetworkConfig.from_dict({"bogus": 1})
    with pytest.raises(TypeError, match="NetworkConfig"):
        GraphAssemblyNetwork({"hidden_channels": 8})
    with pytest.raises(TypeError):
        NetworkConfig(variant="thesis")  # no variant field any more
