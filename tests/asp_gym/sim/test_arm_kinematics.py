"""The robot-only model of the IK (asp_gym/sim/arm_kinematics.py): addresses, limits, home, FK, Jacobian."""

from __future__ import annotations

import numpy as np
import pytest

from asp_gym.sim.arm_kinematics import ArmKinematics
from asp_gym.sim.robot import get_robot


@pytest.fixture(scope="module")
def kin7() -> ArmKinematics:
    return ArmKinematics(get_robot("iiwa7"))


def test_exposed_model_data(kin7) -> None:
    assert kin7.joint_limits.shape == (7, 2)
    np.testing.assert_allclose(np.degrees(kin7.joint_limits[:, 1]), [170, 120, 170, 120, 170, 120, 175])
    assert kin7.arm_qpos_adr.shape == (7,) and kin7.finger_qpos_adr.shape == (2,)
    names = [kin7.model.joint(i).name for i in range(kin7.model.njnt)]
    assert [names[i] for i in kin7.arm_qpos_adr] == [f"robot/joint{i}" for i in range(1, 8)]
    assert [names[i] for i in kin7.finger_qpos_adr] == ["robot/finger_left", "robot/finger_right"]


def test_site_jacobian_matches_finite_differences(kin7) -> None:
    rng = np.random.default_rng(5)
    lo, hi = kin7.joint_limits.T
    for q in [kin7.home_q, rng.uniform(0.5 * lo, 0.5 * hi)]:
        J = kin7.site_jacobian(q)
        assert J.shape == (6, 7)
        p0, R0 = kin7.fk(q)
        h = 1e-6
        J_fd = np.zeros((6, 7))
        for k in range(7):
            dq = np.zeros(7)
            dq[k] = h
            p1, R1 = kin7.fk(q + dq)
            J_fd[:3, k] = (p1 - p0) / h
            W = (R1 @ R0.T - np.eye(3)) / h  # ~ skew(omega), world frame
            J_fd[3:, k] = [W[2, 1], W[0, 2], W[1, 0]]
        np.testing.assert_allclose(J, J_fd, atol=1e-5)


def test_frames_of_the_base_and_the_home_pose(kin7) -> None:
    np.testing.assert_allclose(kin7.base_pos, [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(kin7.base_R, np.eye(3), atol=1e-12)
    pos, mat = kin7.fk(kin7.home_q)
    np.testing.assert_allclose(kin7.home_tcp_b, pos, atol=1e-12)  # base frame = world frame here
    R7 = kin7.data.xmat[kin7.model.jnt_bodyid[kin7.model.joint("robot/joint7").id]].reshape(3, 3)
    kin7.fk(np.zeros(7))
    np.testing.assert_allclose(R7.T @ kin7.site_xmat.reshape(3, 3), kin7.R_7tcp, atol=1e-12)
    offset = ArmKinematics(get_robot("iiwa7_offset"))
    np.testing.assert_allclose(offset.base_pos, [-0.15, 0.30, 0.0], atol=1e-12)
    np.testing.assert_allclose(offset.fk(offset.home_q)[0], pos + [-0.15, 0.30, 0.0], atol=1e-9)


def test_limits_known_values(kin7) -> None:
    q = np.zeros(7)
    assert kin7.within_limits(q) and kin7.limit_violation(q) == 0.0
    q[1] = np.radians(120) + 0.25
    q[6] = -np.radians(175) - 0.5
    assert not kin7.within_limits(q)
    assert kin7.limit_violation(q) == pytest.approx(0.75)
    assert kin7.within_limits(np.stack([np.zeros(7), q])).tolist() == [True, False]
