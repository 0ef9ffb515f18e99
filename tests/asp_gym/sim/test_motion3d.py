"""Grasps of the 3D level and the IK for general tool rotations."""

import numpy as np
import pytest

from asp_gym.sim.ik import TopDownIK
from asp_gym.sim.motion3d import PartPose, grasp_frame, grasps_for, held_boxes_tool, straight_targets
from asp_gym.sim.rotations import topdown_rotation


def _profile(box, local_y_axis=1, ptype=0):
    return PartPose(ptype, box, (box,), local_y_axis)


def test_grasps_of_a_lying_short_profile():
    g = grasps_for(_profile((470, 530, -10, 10, 100, 120)))
    sides = {x.side for x in g}
    assert sides == {"top", "+x", "-x", "+y", "-y"}
    # top: across y (20 mm), 3 offsets x 2 yaws; +-x: across y (horizontal preferred over z); +-y: across z
    assert {x.closing_axis for x in g if x.side == "top"} == {1}
    assert {x.closing_axis for x in g if x.side in ("+x", "-x")} == {1}
    assert {x.closing_axis for x in g if x.side in ("+y", "-y")} == {2}
    assert len(g) == 6 + 2 + 2 + 6 + 6


def test_standing_post_is_not_grasped_lengthwise():
    g = grasps_for(_profile((490, 510, -10, 10, 0, 100), ptype=3))
    assert all(x.closing_axis != 2 for x in g)  # 100 mm does not fit the 85 mm stroke
    assert {x.offset_mm for x in g if x.side == "+x"} == {-20.0, 0.0, 20.0}


def test_bracket_closes_across_its_lateral_faces():
    box = (490, 510, 10, 30, 0, 20)
    g = grasps_for(PartPose(2, box, ((490, 510, 10, 30, 0, 3), (490, 510, 27, 30, 0, 20)), 0))
    assert {x.closing_axis for x in g} == {0}
    assert "+x" not in {x.side for x in g} and "-x" not in {x.side for x in g}


def test_grasp_frame_is_a_rotation_and_the_tcp_sits_inside_the_part():
    pose = _profile((470, 530, -10, 10, 100, 120))
    for g in grasps_for(pose):
        p, R = grasp_frame(pose, g)
        assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
        lo, hi = np.array(pose.box_mm[0::2]) / 1000, np.array(pose.box_mm[1::2]) / 1000
        assert np.all(p > lo) and np.all(p < hi)
        # the approach poses come from outside, along the tool z axis
        t, _ = straight_targets(pose, g)
        assert np.allclose(np.diff(t, axis=0) / np.linalg.norm(np.diff(t, axis=0), axis=1)[:, None], R[:, 2])


def test_held_boxes_map_back_onto_the_part():
    pose = _profile((470, 530, -10, 10, 100, 120))
    for g in grasps_for(pose):
        p, R = grasp_frame(pose, g)
        (c, h), = held_boxes_tool(pose, g, 0.0)
        assert np.allclose(R @ c + p, [0.5, 0.0, 0.11])
        assert np.allclose(np.abs(R) @ h, [0.03, 0.01, 0.01])


def test_oriented_paths_keep_top_down_results():
    ik = TopDownIK("iiwa7", refine=False)
    targets = np.array([[[0.55, 0.1, 0.16], [0.55, 0.1, 0.012]], [[0.45, -0.2, 0.2], [0.45, -0.2, 0.05]]])
    yaws = np.array([0.3, -2.0])
    old = ik.solve_descent(targets, yaws, verify=False)
    new = ik.solve_oriented_paths(targets, topdown_rotation(yaws))
    assert np.array_equal(old.q, new.q) and np.array_equal(old.ok, new.ok)


@pytest.mark.parametrize("side", ["+y", "-y"])
def test_oriented_paths_reach_a_horizontal_slide_in(side):
    ik = TopDownIK("iiwa7", refine=False)
    pose = _profile((520, 580, -10, 10, 100, 120))
    g = next(x for x in grasps_for(pose) if x.side == side and x.offset_mm == 0.0 and not x.flip)
    t, R = straight_targets(pose, g)
    res = ik.solve_oriented_paths(t[None], R[None])
    assert res.ok.all()
    pos, mat = ik.fk(res.q[0])
    assert np.abs(pos - t).max() < 1e-4
    assert np.abs(mat - R[None]).max() < 1e-3


def test_every_part_type_in_every_orientation_has_grasps():
    from asp_gym.assembly3d import Part3D
    from asp_gym.orientation import ORIENTATIONS
    from asp_gym.parts import FRAME_PART_TYPES

    for t in FRAME_PART_TYPES:
        for o in ORIENTATIONS:
            part = Part3D(t, 500.0, 0.0, 200.0, o.quarter_turns)
            pose = PartPose.of(part)
            g = grasps_for(pose)
            assert g, (t, o.quarter_turns)
            sides = {x.side for x in g}
            assert len(sides) >= 3, (t, o.quarter_turns, sides)  # top-down or slide-ins from several sides
            for x in g:
                assert pose.extents_mm[x.closing_axis] <= 80.0
                if t != 2:
                    assert pose.extents_mm[x.closing_axis] == min(
                        pose.extents_mm[a] for a in range(3) if a != {"top": 2, "+x": 0, "-x": 0}.get(x.side, 1))
