"""Node input features: positional encodings, FeatureConfig sizes, and the geometric inputs of
asp_gym.features (robot base frame, face contacts) that the relational network reads."""

import math

import numpy as np
import pytest
from toys import toy_assemblies

from agents.features import FeatureConfig, sinusoidal_encoding
from asp_gym import AssemblyGraph
from asp_gym.features import part_workspace_cm, surface_contact_cm, surface_workspace_m
from asp_gym.sim.robot import get_robot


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


def test_part_workspace_in_the_robot_base_frame():
    a = toy_assemblies()[0]  # part 0: the long profile centred at (500, 0) mm
    np.testing.assert_allclose(part_workspace_cm(a)[0], [50.0, 50.0, 0.0], atol=1e-4)
    # iiwa7_offset: base at (-0.15, 0.30) m, so the part lies at (0.65, -0.30) m in its base frame
    off = part_workspace_cm(a, "iiwa7_offset")
    np.testing.assert_allclose(off[0], [math.hypot(65.0, 30.0), 65.0, -30.0], atol=1e-4)
    np.testing.assert_allclose(off, part_workspace_cm(a, get_robot("iiwa7_offset")))
    # a base turned by 90 degrees sees the part on its -y axis
    turned = get_robot("iiwa7").with_base((0.0, 0.0, 0.0), 90.0)
    np.testing.assert_allclose(part_workspace_cm(a, turned)[0], [50.0, 0.0, -50.0], atol=1e-4)


def test_surface_workspace_normals_and_centres():
    a = toy_assemblies()[0]
    sws = surface_workspace_m(a)
    assert sws.shape == (len(a.surfaces), 4)
    np.testing.assert_allclose(np.linalg.norm(sws[:, :2], axis=1), 1.0, atol=1e-6)
    for k, s in enumerate(a.surfaces):  # the outward normals are the world axes for the default robot
        expected = {"+x": (1, 0), "-x": (-1, 0), "+y": (0, 1), "-y": (0, -1)}[s.normal]
        np.testing.assert_allclose(sws[k, :2], expected, atol=1e-6)
    off = surface_workspace_m(a, "iiwa7_offset")  # translated base: same normals, shifted centres
    np.testing.assert_allclose(off[:, :2], sws[:, :2], atol=1e-6)
    np.testing.assert_allclose(off[:, 2:] - sws[:, 2:], np.tile([0.15, -0.30], (len(a.surfaces), 1)), atol=1e-6)
    turned = surface_workspace_m(a, get_robot("iiwa7").with_base((0.0, 0.0, 0.0), 90.0))
    np.testing.assert_allclose(turned[:, 0], sws[:, 1], atol=1e-6)  # rotated by -90 degrees
    np.testing.assert_allclose(turned[:, 1], -sws[:, 0], atol=1e-6)


def test_contact_features():
    a = toy_assemblies()[1]  # three long profiles stacked flush in y: 0 in the middle
    c = surface_contact_cm(a)
    surfs = a.surfaces
    g = AssemblyGraph.from_assembly(a)
    touching_pairs = 0
    for i, si in enumerate(surfs):
        for j, sj in enumerate(surfs):
            touching = (si.part != sj.part and g.relation[i, j] == 0 and si.normal[1] == sj.normal[1] == "y"
                        and si.normal != sj.normal)
            if touching:  # the long faces between neighbouring profiles: facing, 18 cm overlap
                touching_pairs += 1
                assert c[i, j, 0] == 1 and c[i, j, 1] == pytest.approx(18.0)
    assert touching_pairs == 4  # two interfaces, both directions
    # the outer profiles' inner faces face each other too, across the middle profile (2 cm apart)
    for i, j in np.argwhere(c[..., 0] == 1):
        assert g.relation[i, j] == 0 or (surfs[i].part != 0 and surfs[j].part != 0 and g.relation[i, j] == 2.0)
    assert int(c[..., 0].sum()) == touching_pairs + 2
    np.testing.assert_array_equal(c[..., :2], c[..., :2].transpose(1, 0, 2))
    # coplanar end faces of the stacked profiles (same normal, distance 0) are not facing
    ends = [i for i, s in enumerate(surfs) if s.normal == "+x"]
    assert all(c[i, j, 0] == 0 for i in ends for j in ends)
    # overlap ends on face i are symmetric about its centre for these equal-length stacked profiles
    i, j = np.argwhere(c[:, :, 0] == 1)[0]
    assert c[i, j, 2] == pytest.approx(-9.0) and c[i, j, 3] == pytest.approx(9.0)
