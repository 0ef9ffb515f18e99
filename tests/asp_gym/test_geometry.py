"""asp_gym.geometry: poses in the robot base frame, part and face features, all in metres."""

import math

import numpy as np
import pytest
from toys import toy_assemblies

from asp_gym import AssemblyGraph
from asp_gym.geometry import (
    MAX_DISTANCE_M,
    base_pose,
    geometry_from_part_workspace,
    part_workspace_m,
    surface_contact_m,
    surface_workspace_m,
)
from asp_gym.sim.robot import get_robot


def test_base_pose_round_trip():
    pose = base_pose(get_robot("iiwa7").with_base((0.2, -0.1, 0.0), 30.0))
    assert (pose.x_m, pose.y_m, pose.yaw_rad) == (0.2, -0.1, pytest.approx(math.radians(30.0)))
    x, y = np.array([0.5, -0.3, 1.2]), np.array([0.0, 0.7, -0.4])
    bx, by = pose.to_base(x, y)
    wx, wy = pose.to_world(bx, by)
    np.testing.assert_allclose(wx, x, atol=1e-12)
    np.testing.assert_allclose(wy, y, atol=1e-12)
    # the base's own x axis points along its yaw
    np.testing.assert_allclose(pose.to_base(0.2 + math.cos(math.radians(30)), -0.1 + math.sin(math.radians(30))),
                               (1.0, 0.0), atol=1e-12)
    assert base_pose(None) == base_pose("iiwa7") == base_pose(get_robot("iiwa7"))
    assert MAX_DISTANCE_M == 4.0


def test_part_workspace_in_the_robot_base_frame():
    a = toy_assemblies()[0]  # part 0: the long profile centred at (500, 0) mm
    np.testing.assert_allclose(part_workspace_m(a)[0], [0.5, 0.5, 0.0], atol=1e-6)
    # iiwa7_offset: base at (-0.15, 0.30) m, so the part lies at (0.65, -0.30) m in its base frame
    off = part_workspace_m(a, "iiwa7_offset")
    np.testing.assert_allclose(off[0], [math.hypot(0.65, 0.30), 0.65, -0.30], atol=1e-6)
    np.testing.assert_allclose(off, part_workspace_m(a, get_robot("iiwa7_offset")))
    # a base turned by 90 degrees sees the part on its -y axis
    turned = get_robot("iiwa7").with_base((0.0, 0.0, 0.0), 90.0)
    np.testing.assert_allclose(part_workspace_m(a, turned)[0], [0.5, 0.0, -0.5], atol=1e-6)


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
    c = surface_contact_m(a)
    surfs = a.surfaces
    g = AssemblyGraph.from_assembly(a)
    touching_pairs = 0
    for i, si in enumerate(surfs):
        for j, sj in enumerate(surfs):
            touching = (si.part != sj.part and g.relation[i, j] == 0 and si.normal[1] == sj.normal[1] == "y"
                        and si.normal != sj.normal)
            if touching:  # the long faces between neighbouring profiles: facing, 0.18 m overlap
                touching_pairs += 1
                assert c[i, j, 0] == 1 and c[i, j, 1] == pytest.approx(0.18)
    assert touching_pairs == 4  # two interfaces, both directions
    # the outer profiles' inner faces face each other too, across the middle profile (0.02 m apart)
    for i, j in np.argwhere(c[..., 0] == 1):
        assert g.relation[i, j] == 0 or (surfs[i].part != 0 and surfs[j].part != 0 and g.relation[i, j] == np.float32(0.02))
    assert int(c[..., 0].sum()) == touching_pairs + 2
    np.testing.assert_array_equal(c[..., :2], c[..., :2].transpose(1, 0, 2))
    # coplanar end faces of the stacked profiles (same normal, distance 0) are not facing
    ends = [i for i, s in enumerate(surfs) if s.normal == "+x"]
    assert all(c[i, j, 0] == 0 for i in ends for j in ends)
    # overlap ends on face i are symmetric about its centre for these equal-length stacked profiles
    i, j = np.argwhere(c[:, :, 0] == 1)[0]
    assert c[i, j, 2] == pytest.approx(-0.09) and c[i, j, 3] == pytest.approx(0.09)


@pytest.mark.parametrize("robot", ["iiwa7", "iiwa7_offset"])
def test_geometry_rebuilt_from_the_part_workspace(robot):
    """An observation's part_workspace [m] and graph arrays give back the faces' workspace and contacts."""
    for a in toy_assemblies():
        g = AssemblyGraph.from_assembly(a)
        geom = geometry_from_part_workspace(part_workspace_m(a, robot), g.part_type, g.surface_type,
                                            g.surface_part, g.relation, robot)
        np.testing.assert_allclose(surface_workspace_m(geom, robot), surface_workspace_m(a, robot), atol=1e-6)
        np.testing.assert_allclose(surface_contact_m(geom), surface_contact_m(a), atol=1e-6)
