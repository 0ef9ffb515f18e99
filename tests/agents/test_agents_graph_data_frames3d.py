"""The 3D level's graph as model inputs (agents/graph_data3d.py, the frames3d paths of graph_data / features):
six surfaces per part, the axis of parallel pairs, poses in the robot base frame [m], the per-state stable /
held flags; the dense and the PyG paths agree; the flat level's inputs and sizes are unchanged."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch_geometric.data import Batch

from agents.features import FeatureConfig
from agents.graph_data import AssemblyTensors, assembly_to_heterodata, collate
from agents.graph_data3d import state_status
from agents.model import GraphAssemblyNetwork, NetworkConfig, network_config
from agents.step_scores import NetworkScorer
from asp_gym.assembly3d import Assembly3D, Part3D
from asp_gym.parts import PartType

F3D = FeatureConfig(level="frames3d", contact=True, workspace=True)


def _post(x, y=0.0):
    return Part3D(PartType.POST, x, y, 50.0, (0, 1, 0))  # standing: 20 x 20 x 100 mm on the table


@pytest.fixture(scope="module")
def beam_on_posts() -> Assembly3D:
    """Posts at x = 500 and 600 mm, a 120 mm beam on their tops (x 490-610, z 100-120): parts 0 post, 1 beam,
    2 post (canonical order by the distance from the robot base)."""
    a = Assembly3D([_post(500), _post(600), Part3D(PartType.MEDIUM_PROFILE, 550, 0, 110)])
    assert a.part_types.tolist() == [int(PartType.POST), int(PartType.MEDIUM_PROFILE), int(PartType.POST)]
    return a


def test_tensors_of_a_beam_on_two_posts(beam_on_posts):
    t = AssemblyTensors.from_assembly(beam_on_posts)
    assert t.level == "frames3d" and t.num_parts == 3 and t.num_surfaces == 18
    assert t.surface_part.tolist() == [0] * 6 + [1] * 6 + [2] * 6
    ws = t.workspace_m.numpy()
    assert ws.shape == (3, 13)
    np.testing.assert_allclose(ws[1], [0.55, 0.55, 0.0, 0.11, 1, 0, 0, 0, 1, 0, 0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(ws[0, :4], [0.5, 0.5, 0.0, 0.05], atol=1e-6)
    np.testing.assert_allclose(ws[0, 4:].reshape(3, 3) @ [1, 0, 0], [0, 0, -1], atol=1e-6)  # long axis vertical
    sp = t.surface_workspace_m.numpy()
    np.testing.assert_allclose(sp[6], [0, 0, 1, 0.55, 0.0, 0.12], atol=1e-6)  # the beam's +z face
    np.testing.assert_allclose(sp[11], [0, 0, -1, 0.55, 0.0, 0.10], atol=1e-6)  # its -z face
    np.testing.assert_allclose(sp[2], [1, 0, 0, 0.51, 0.0, 0.05], atol=1e-6)  # post 0's +x face
    c = t.contact_m.numpy()
    np.testing.assert_allclose(c[11, 0], [1, 0.02, 0.02], atol=1e-7)  # beam bottom on post 0's top
    np.testing.assert_allclose(c[0, 11], [1, 0.02, 0.02], atol=1e-7)
    np.testing.assert_allclose(c[6, 0], [0, 0.02, 0.02], atol=1e-7)  # same normals: overlap, no touch
    assert c[0, 1].tolist() == [0, 0, 0] and c[0, 6 + 1].tolist() == [0, 0, 0]  # same part / orthogonal
    np.testing.assert_allclose(c[2, 16], [0, 0.02, 0.1], atol=1e-7)  # post 0's +x and post 2's -x: 80 mm apart
    e = t.edge_attr(F3D)  # [relation (cm), axis one-hot x y z, touching, overlap a, overlap b (cm)]
    assert e.shape == (18, 18, F3D.edge_dim) == (18, 18, 7)
    np.testing.assert_allclose(e[11, 0].numpy(), [0, 0, 0, 1, 1, 2.0, 2.0], atol=1e-5)
    np.testing.assert_allclose(e[6, 0].numpy(), [2.0, 0, 0, 1, 0, 2.0, 2.0], atol=1e-5)  # planes 2 cm apart
    np.testing.assert_allclose(e[2, 16].numpy(), [8.0, 1, 0, 0, 0, 2.0, 10.0], atol=1e-5)
    assert e[0, 1].tolist() == [1, 0, 0, 0, 0, 0, 0] and e[0, 7].tolist() == [-1, 0, 0, 0, 0, 0, 0]


def test_state_status_marks_the_held_beam(beam_on_posts):
    t = AssemblyTensors.from_assembly(beam_on_posts)
    states = torch.tensor([0, 0b011, 0b111, 0b101])
    s = state_status([t], torch.zeros(4, dtype=torch.long), states, 3)
    assert s[:, :, 0].tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 1], [1, 0, 1]]  # stable
    assert s[:, :, 1].tolist() == [[0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 0]]  # held: the beam on one post
    b = collate([t], [0, 0], [0b011, 0b111], features=F3D)
    assert b.x_part.shape == (2, 3, F3D.part_dim) == (2, 3, 2 + 16 + 13 + 1 + 2)
    assert b.x_part[0, :, -3].tolist() == [1, 0, 1]  # on the table: the posts
    assert b.x_part[0, :, -2:].tolist() == [[1, 0], [0, 1], [0, 0]]
    assert b.x_part[1, :, -2:].tolist() == [[1, 0], [1, 0], [1, 0]]
    assert b.flags.tolist() == [[1, 1, 0], [1, 1, 1]]
    hd = assembly_to_heterodata(t, 0b011, F3D)
    torch.testing.assert_close(hd["part"].x, b.x_part[0])


def _mixed() -> list[Assembly3D]:
    return [
        Assembly3D([_post(500), _post(600), Part3D(PartType.MEDIUM_PROFILE, 550, 0, 110)]),
        Assembly3D([_post(500), Part3D(PartType.SHORT_PROFILE, 520, 0, 110)]),
        Assembly3D([_post(450, 100), _post(590, 100), Part3D(PartType.MEDIUM_PROFILE, 520, 100, 90),
                    Part3D(PartType.ANGLE_BRACKET, 470, 100, 70, (2, 0, 0)),
                    Part3D(PartType.ANGLE_BRACKET, 570, 100, 70, (0, 2, 0))]),
    ]


@pytest.mark.parametrize("variant,kw", [("thesis", {}), ("relational", {}), ("relational", {"state_blocks": 1}),
                                        ("thesis", {"contact": True, "workspace": True})])
def test_dense_path_matches_pyg_path_on_frames3d(variant, kw):
    torch.manual_seed(0)
    feats = {k: kw.pop(k) for k in ("contact", "workspace") if k in kw}
    cfg = network_config(variant, hidden_channels=24, pair_channels=8, features={"level": "frames3d", **feats}, **kw)
    m = GraphAssemblyNetwork(cfg).double().eval()
    asms = _mixed()
    ts = [AssemblyTensors.from_assembly(a) for a in asms]
    cases = [(0, 0), (0, 0b011), (1, 0b11), (2, 0b00111), (2, 0b11111), (1, 0b01)]
    db = collate(ts, [g for g, _ in cases], [s for _, s in cases], features=cfg.features)
    hb = Batch.from_data_list([assembly_to_heterodata(ts[g], s, cfg.features) for g, s in cases])
    for f in ("x_surface", "relation", "x_part"):
        setattr(db, f, getattr(db, f).double())
    for key in ("part", "surface"):
        hb[key].x = hb[key].x.double()
    hb[("surface", "relation", "surface")].edge_attr = hb[("surface", "relation", "surface")].edge_attr.double()
    with torch.no_grad():
        torch.testing.assert_close(m.forward_dense(db)[db.part_mask], m(hb), atol=1e-9, rtol=1e-9)
    held = db.x_part[1, :, -1]
    assert held.tolist() == [0, 1, 0, 0, 0]  # the beam alone on one post is held


def test_network_sizes_per_level():
    assert GraphAssemblyNetwork().num_parameters() == 51_701  # the thesis's network, flat level
    assert GraphAssemblyNetwork(network_config("relational")).num_parameters() == 203_309
    rel3d = network_config("relational", features={"level": "frames3d"})
    assert rel3d.variant == "relational" and rel3d.features.frames3d
    assert (rel3d.features.part_dim, rel3d.features.surface_dim, rel3d.features.edge_dim) == (34, 23, 7)
    assert GraphAssemblyNetwork(rel3d).num_parameters() > 203_309
    thesis3d = network_config("thesis", features={"level": "frames3d"})
    assert thesis3d.variant == "thesis" and GraphAssemblyNetwork(thesis3d).num_parameters() > 51_701
    flat = FeatureConfig()
    assert flat.level == "flat" and flat.status_dim == 0 and (flat.part_dim, flat.surface_dim, flat.edge_dim) == (
        18, 17, 1)
    stored = NetworkConfig().to_dict()
    del stored["features"]["level"]  # a checkpoint written before the 3D level
    assert NetworkConfig.from_dict(stored) == NetworkConfig()
    with pytest.raises(ValueError, match="level='cube' is not one of"):
        FeatureConfig(level="cube")


def test_a_network_refuses_an_assembly_of_another_level(beam_on_posts):
    flat_net = GraphAssemblyNetwork(NetworkConfig(hidden_channels=8))
    with pytest.raises(ValueError, match="reads 'flat' assembly graphs, this assembly is 'frames3d'"):
        NetworkScorer(flat_net).for_assembly(beam_on_posts)
    net3d = GraphAssemblyNetwork(network_config("thesis", hidden_channels=8, features={"level": "frames3d"}))
    p = NetworkScorer(net3d).for_assembly(beam_on_posts)([0, 0b011])
    assert p.shape == (2, 3) and np.all((p > 0) & (p < 1))
