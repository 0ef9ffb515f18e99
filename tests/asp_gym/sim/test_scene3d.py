"""The 3D level's scene: menagerie-sized capsules in memory only, self-collision bits, holders, held sets."""

import mujoco
import numpy as np

from asp_gym.sim.motion3d import PartPose, grasps_for, held_boxes_tool
from asp_gym.sim.robot import get_robot
from asp_gym.sim.scene import ROBOT_PREFIX
from asp_gym.sim.scene3d import (
    HOLDER_GROW_MM,
    HOLDER_HEIGHT_MM,
    MENAGERIE_RADII_M,
    build_scene3d,
    holder_box_mm,
    robot_spec_3d,
    set_held,
)


def test_radii_at_least_menagerie_and_the_flat_robot_unchanged():
    robot = get_robot("iiwa7")
    spec3d = robot_spec_3d(robot, 0.06)
    flat = robot.load_spec()
    for name, r in MENAGERIE_RADII_M.items():
        assert spec3d.geom(name).size[0] >= r
        assert flat.geom(name).size[0] < r  # the shipped file keeps its own radii
        assert (spec3d.geom(name).contype, spec3d.geom(name).conaffinity) == (3, 2)


def test_holder_box_and_owners():
    pose = PartPose(0, (470, 530, -10, 10, 0, 20), ((470, 530, -10, 10, 0, 20),), 1)
    assert holder_box_mm(pose) == (470 - HOLDER_GROW_MM, 530 + HOLDER_GROW_MM, -10 - HOLDER_GROW_MM,
                                   10 + HOLDER_GROW_MM, 20, 20 + HOLDER_HEIGHT_MM)
    robot = get_robot("iiwa7")
    g = grasps_for(pose)[0]
    sc = build_scene3d(robot, robot_spec_3d(robot, 0.06), [pose], present=[0], holders=[0], shrink_mm=0.5,
                       margin_m=0.06, held_sets=[held_boxes_tool(pose, g, 0.5)])
    m = sc.model
    assert sc.owner[m.geom("part0_0").id] == 0 and sc.owner[m.geom("holder0").id] == 1
    assert sc.owner[m.geom("table").id] == -2
    held = sc.held_geoms[0][0]
    assert m.geom_contype[held] == 0  # off until chosen
    set_held(sc, 0)
    assert (m.geom_contype[held], m.geom_conaffinity[held]) == (1, 2)
    assert sc.chain[m.geom(ROBOT_PREFIX + "link4").id] == 4 and sc.chain[held] == 7


def test_zero_pose_has_no_self_contact_and_a_folded_arm_has():
    robot = get_robot("iiwa7")
    pose = PartPose(0, (470, 530, -10, 10, 0, 20), ((470, 530, -10, 10, 0, 20),), 1)
    sc = build_scene3d(robot, robot_spec_3d(robot, 0.0), [pose], present=[], holders=[], shrink_mm=0.5,
                       margin_m=0.0)
    m, d = sc.model, sc.data

    def self_contacts(q):
        d.qpos[:] = 0.0
        d.qpos[sc.arm_qpos] = np.radians(q)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        g = d.contact.geom
        return int(((sc.owner[g[:, 0]] == -1) & (sc.owner[g[:, 1]] == -1) & (d.contact.dist < 0)).sum())

    assert self_contacts((0, 0, 0, 0, 0, 0, 0)) == 0
    assert self_contacts((0, 0, 0, -120, 0, 120, 0)) > 0  # the hand folded back onto the upper arm
