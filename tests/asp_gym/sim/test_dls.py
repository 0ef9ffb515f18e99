"""Damped least squares (asp_gym/sim/dls.py): convergence to a known solution, limits, the generic seed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asp_gym.sim.arm_kinematics import ArmKinematics
from asp_gym.sim.dls import dls_solve, generic_seed
from asp_gym.sim.robot import get_robot
from asp_gym.sim.rotations import rotation_angle, topdown_rotation

OPTS = {"max_iter": 50, "damping": 1e-3, "pos_tol_m": 1e-4, "rot_tol_rad": 1e-3}


@pytest.fixture(scope="module")
def kin7() -> ArmKinematics:
    return ArmKinematics(get_robot("iiwa7"))


def test_dls_returns_to_a_known_pose_from_a_perturbed_seed(kin7) -> None:
    rng = np.random.default_rng(1)
    lo, hi = kin7.joint_limits.T
    for _ in range(5):
        q_true = rng.uniform(0.5 * lo, 0.5 * hi)
        pos, mat = kin7.fk(q_true)
        q = dls_solve(kin7, q_true + rng.normal(0, 0.05, 7), pos, mat, **OPTS)
        p, m = kin7.fk(q)
        assert np.linalg.norm(p - pos) < 1e-5 and rotation_angle(m, mat) < 1e-4
        assert kin7.within_limits(q)


def test_dls_stays_within_limits_and_zero_iterations_only_clip(kin7) -> None:
    q0 = kin7.joint_limits[:, 1] + 0.3  # every joint beyond its upper limit
    np.testing.assert_array_equal(dls_solve(kin7, q0, np.zeros(3), np.eye(3), **{**OPTS, "max_iter": 0}),
                                  kin7.joint_limits[:, 1])
    q = dls_solve(kin7, q0, np.array([0.6, 0.0, 0.05]), topdown_rotation(0.0), **OPTS)
    assert kin7.within_limits(q)


def test_generic_seed_turns_joint1_to_the_target_and_stays_within_limits(kin7) -> None:
    home_az = math.atan2(kin7.home_tcp_b[1], kin7.home_tcp_b[0])
    for az in (-2.5, -0.4, 0.0, 1.2, 3.0):
        target = np.array([0.6 * math.cos(az), 0.6 * math.sin(az), 0.05])
        q = generic_seed(kin7, target, yaw=0.7)
        assert kin7.within_limits(q)
        expected = np.clip(kin7.home_q[0] + (az - home_az + math.pi) % (2 * math.pi) - math.pi,
                           *kin7.joint_limits[0])
        assert q[0] == pytest.approx(expected)
        np.testing.assert_array_equal(q[1:6], kin7.home_q[1:6])
