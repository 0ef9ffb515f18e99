"""Assembly graphs as model inputs: HeteroData layout, observations, dense batches, permutations, and the
robot whose base frame the geometric inputs use."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch_geometric.data import Batch
from toys import toy_assemblies

import asp_gym  # noqa: F401  (registers AssemblySeq-v0)
from agents.features import FeatureConfig, sinusoidal_encoding
from agents.graph_data import (
    SP_EDGE,
    SS_EDGE,
    AssemblyTensors,
    assembly_to_heterodata,
    collate,
    obs_to_heterodata,
    state_of_obs,
)
from asp_gym import AssemblyGraph
from asp_gym.generator import AssemblyGenerator
from asp_gym.geometry import part_workspace_m, surface_contact_m, surface_workspace_m
from asp_gym.sim.robot import get_robot

GEOMETRY = FeatureConfig(contact=True, workspace=True)


def test_heterodata_layout_on_t_joint():
    a = toy_assemblies()[0]  # long profile (4 surfaces), short profile (4), bracket (2)
    g = AssemblyGraph.from_assembly(a)
    d = assembly_to_heterodata(a, state=0b010, target=0b101)
    assert d["part"].x.shape == (3, 1 + 1 + 16)
    assert d["surface"].x.shape == (10, 1 + 16)
    np.testing.assert_array_equal(d["part"].x[:, 0].numpy(), [0, 1, 0])
    np.testing.assert_array_equal(d["part"].x[:, 1].numpy(), g.part_type)
    np.testing.assert_array_equal(d["surface"].x[:, 0].numpy(), g.surface_type)
    np.testing.assert_allclose(d["part"].x[:, 2:].numpy(), sinusoidal_encoding(range(3)).numpy())
    np.testing.assert_allclose(d["surface"].x[:, 1:].numpy(), sinusoidal_encoding(range(10)).numpy())
    ei, ea = d[SS_EDGE].edge_index, d[SS_EDGE].edge_attr
    assert ei.shape == (2, 100) and ea.shape == (100, 1)  # complete graph with self loops
    rel = g.relation[ei[1].numpy(), ei[0].numpy()]
    same = g.surface_part[ei[1].numpy()] == g.surface_part[ei[0].numpy()]
    rel_cm = np.where(same | (rel < 0), rel, rel * 100.0)  # the network reads the distances in cm (default unit)
    np.testing.assert_allclose(ea[:, 0].numpy(), rel_cm, rtol=1e-6)
    self_loops = ei[0] == ei[1]
    assert int(self_loops.sum()) == 10 and torch.all(ea[self_loops] == 0)
    sp = d[SP_EDGE].edge_index
    assert sp.shape == (2, 10)
    np.testing.assert_array_equal(sp[1].numpy(), g.surface_part)
    np.testing.assert_array_equal(d["part"].y.numpy(), [1, 0, 1])
    np.testing.assert_array_equal(assembly_to_heterodata(a, 0, target=[0, 1, 1])["part"].y.numpy(), [0, 1, 1])
    with pytest.raises(ValueError, match="shape"):
        assembly_to_heterodata(a, 0, target=[0, 1])


def test_no_id_encoding_dims():
    a = toy_assemblies()[0]
    cfg = FeatureConfig(pe_mode="none")
    d = assembly_to_heterodata(a, 0b001, cfg)
    assert d["part"].x.shape == (3, cfg.part_dim) == (3, 2)
    assert d["surface"].x.shape == (10, cfg.surface_dim) == (10, 1)
    types = AssemblyGraph.from_assembly(a).part_type
    np.testing.assert_array_equal(d["part"].x.numpy(), np.stack([[1, 0, 0], types], axis=1))  # [flag, type]


def test_geometric_inputs_and_their_robot():
    a = toy_assemblies()[0]
    d = assembly_to_heterodata(a, 0, GEOMETRY)
    assert d["part"].x.shape[1] == GEOMETRY.part_dim == 18 + 3
    assert d["surface"].x.shape[1] == GEOMETRY.surface_dim == 17 + 4
    assert d[SS_EDGE].edge_attr.shape == (100, 5)
    # part 0 is the long profile at (500, 0) mm: radius 0.5 m, x 0.5 m, y 0 m
    np.testing.assert_allclose(d["part"].x[0, -3:].numpy(), [0.5, 0.5, 0.0], atol=1e-6)
    base = AssemblyTensors.from_assembly(a)
    off = AssemblyTensors.from_assembly(a, "iiwa7_offset")
    np.testing.assert_allclose(off.workspace_m.numpy(), part_workspace_m(a, "iiwa7_offset"))
    np.testing.assert_allclose(off.surface_workspace_m.numpy(), surface_workspace_m(a, "iiwa7_offset"))
    assert not torch.allclose(off.workspace_m, base.workspace_m)
    assert not torch.allclose(off.surface_workspace_m, base.surface_workspace_m)
    # the graph itself and the face contacts do not depend on the robot
    torch.testing.assert_close(off.relation, base.relation)
    torch.testing.assert_close(off.contact_m, base.contact_m)
    np.testing.assert_allclose(base.contact_m.numpy(), surface_contact_m(a))
    d_off = assembly_to_heterodata(a, 0, GEOMETRY, robot="iiwa7_offset")
    torch.testing.assert_close(d_off["part"].x, assembly_to_heterodata(off, 0, GEOMETRY)["part"].x)
    assert not torch.allclose(d_off["part"].x, d["part"].x)
    with pytest.raises(ValueError, match="workspace"):
        AssemblyTensors(base.part_type, base.surface_type, base.surface_part, base.relation).part_x_static(GEOMETRY)
    with pytest.raises(ValueError, match="contact"):
        AssemblyTensors(base.part_type, base.surface_type, base.surface_part, base.relation).edge_attr(GEOMETRY)


def test_obs_to_heterodata_matches_assembly():
    a = toy_assemblies()[2]
    env = gym.make("AssemblySeq-v0", max_parts=7)
    obs, info = env.reset(seed=0, options={"assembly": a})
    a0 = int(np.flatnonzero(info["action_mask"])[0])
    obs, *_ = env.step(a0)
    assert state_of_obs(obs) == 1 << a0
    d1 = obs_to_heterodata(obs)
    d2 = assembly_to_heterodata(a, 1 << a0)
    for key in ("part", "surface"):
        torch.testing.assert_close(d1[key].x, d2[key].x)
    for et in (SS_EDGE, SP_EDGE):
        torch.testing.assert_close(d1[et].edge_index, d2[et].edge_index)
    torch.testing.assert_close(d1[SS_EDGE].edge_attr, d2[SS_EDGE].edge_attr)
    env.close()


@pytest.mark.parametrize("robot", [None, "iiwa7_offset", get_robot("iiwa7").with_base((0.05, -0.1, 0.0), 90.0)],
                         ids=["default", "offset", "turned"])
def test_obs_geometry_reconstruction_matches_assembly(robot):
    """An env observation with ``workspace_features=True`` holds enough to rebuild every geometric input,
    in the env robot's base frame (translated or turned)."""
    env = gym.make("AssemblySeq-v0", max_parts=7, workspace_features=True, robot=robot)
    rng = np.random.default_rng(0)
    gen = AssemblyGenerator(3, 7)
    for a in toy_assemblies() + [gen.sample(rng) for _ in range(3)]:
        obs, _ = env.reset(options={"assembly": a})
        d1 = obs_to_heterodata(obs, GEOMETRY, robot=robot)
        d2 = assembly_to_heterodata(a, 0, GEOMETRY, robot=robot)
        torch.testing.assert_close(d1["part"].x, d2["part"].x, atol=1e-4, rtol=1e-5)
        torch.testing.assert_close(d1["surface"].x, d2["surface"].x, atol=1e-4, rtol=1e-5)
        torch.testing.assert_close(d1[SS_EDGE].edge_attr, d2[SS_EDGE].edge_attr, atol=1e-4, rtol=1e-5)
    env.close()


def test_collate_matches_heterodata_batch():
    asms = toy_assemblies()
    ts = [AssemblyTensors.from_assembly(a) for a in asms[:3]]
    gi, st, tg = [0, 1, 1, 2], [0, 1, 3, 5], [1, 2, 4, 8]
    b = collate(ts, gi, st, tg)
    hb = Batch.from_data_list([assembly_to_heterodata(asms[g], s, target=t) for g, s, t in zip(gi, st, tg, strict=True)])
    torch.testing.assert_close(b.x_part[b.part_mask], hb["part"].x)
    torch.testing.assert_close(b.target[b.part_mask], hb["part"].y)
    assert b.x_surface.shape[0] == 3 and b.num_states == 4
    assert b.part_mask.sum(1).tolist() == [asms[g].num_parts for g in gi]
    # padded relation entries are zero and masked out
    m0 = ts[0].num_surfaces
    assert torch.all(b.relation[0, m0:, :] == 0) and not b.surface_mask[0, m0:].any()
    torch.testing.assert_close(b.flags, b.x_part[..., 0])


def test_permuted_ids_are_a_permutation():
    a = toy_assemblies()[3]
    cfg = FeatureConfig(permute_parts=True, permute_surfaces=True)
    d = assembly_to_heterodata(a, 0, cfg, generator=torch.Generator().manual_seed(3))
    canon = assembly_to_heterodata(a, 0)
    rows = {tuple(np.round(r, 5)) for r in d["surface"].x[:, 1:].numpy()}
    assert rows == {tuple(np.round(r, 5)) for r in canon["surface"].x[:, 1:].numpy()}
    assert not torch.equal(d["surface"].x, canon["surface"].x)
    torch.testing.assert_close(d["surface"].x[:, 0], canon["surface"].x[:, 0])  # types stay in place
    rnd = assembly_to_heterodata(a, 0, FeatureConfig(pe_mode="random"), generator=torch.Generator().manual_seed(0))
    ids = rnd["part"].x[:, 2:]
    assert ids.shape == canon["part"].x[:, 2:].shape and ids.abs().max() <= 1
    assert not torch.allclose(ids, canon["part"].x[:, 2:])
    again = assembly_to_heterodata(a, 0, FeatureConfig(pe_mode="random"), generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(again["part"].x, rnd["part"].x)  # seeded by the generator


def _old_units(t: AssemblyTensors) -> AssemblyTensors:
    """The tensors in the numbers of the code before the SI change: relation distances and contact
    lengths in cm (x 100; the codes 1 / -1 and ``facing`` kept), workspace in m."""
    same = t.surface_part[:, None] == t.surface_part[None, :]
    rel_cm = torch.where(same | (t.relation < 0), t.relation, t.relation * 100.0)
    contact_cm = torch.cat([t.contact_m[..., :1], t.contact_m[..., 1:] * 100.0], dim=-1)
    return AssemblyTensors(t.part_type, t.surface_type, t.surface_part, rel_cm, t.workspace_m,
                           t.surface_workspace_m, contact_cm)


def test_trained_models_see_their_old_numbers():
    """A network built for cm relations and contacts (every stored checkpoint: no unit fields) gives the
    same outputs from the metres of asp_gym.geometry as the old code gave from its cm arrays."""
    from agents.model import GraphAssemblyNetwork, network_config
    from agents.model_config import NetworkConfig

    cfg = network_config("relational", hidden_channels=16, pair_channels=8, relation_heads=2)
    stored = cfg.to_dict()
    for key in ("relation_unit_m", "workspace_unit_m", "contact_unit_m"):
        stored["features"].pop(key)  # a checkpoint written before the unit fields existed
    loaded = NetworkConfig.from_dict(stored)
    assert loaded == cfg
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(3)
        net = GraphAssemblyNetwork(loaded).eval()
    raw = dataclasses.replace(loaded.features, relation_unit_m=1.0, workspace_unit_m=1.0, contact_unit_m=1.0)
    new_t = [AssemblyTensors.from_assembly(a, "iiwa7_offset") for a in toy_assemblies()]
    old_t = [_old_units(t) for t in new_t]
    gi = [g for g, t in enumerate(new_t) for _ in range(1 << t.num_parts)]
    states = [s for t in new_t for s in range(1 << t.num_parts)]
    new_b = collate(new_t, gi, states, features=loaded.features)
    old_b = collate(old_t, gi, states, features=raw)  # units 1: the arrays as they are (the old code path)
    assert float(old_b.relation[..., 0].abs().max()) > 10.0  # really cm: the toys span > 10 cm
    torch.testing.assert_close(new_b.relation, old_b.relation, rtol=0, atol=1e-5)
    torch.testing.assert_close(new_b.x_surface, old_b.x_surface, rtol=0, atol=1e-6)
    torch.testing.assert_close(new_b.x_part, old_b.x_part, rtol=0, atol=1e-6)
    with torch.no_grad():
        diff = (net.forward_dense(new_b) - net.forward_dense(old_b)).abs().max()
    assert float(diff) < 1e-5
