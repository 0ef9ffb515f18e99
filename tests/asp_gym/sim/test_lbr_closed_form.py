"""The closed-form LBR IK (asp_gym/sim/lbr_closed_form.py): every branch exact, the reach band, no closed form."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from asp_gym.sim.arm_kinematics import ArmKinematics
from asp_gym.sim.lbr_closed_form import BRANCHES, LBRClosedForm
from asp_gym.sim.robot import get_robot
from asp_gym.sim.rotations import rotation_angle, topdown_rotation


@pytest.fixture(scope="module")
def kin7() -> ArmKinematics:
    return ArmKinematics(get_robot("iiwa7"))


def _ring(radius, azimuth, z):
    return np.stack([radius * np.cos(azimuth), radius * np.sin(azimuth), np.full(np.shape(radius), z)], -1)


def test_all_closed_form_branches_are_exact(kin7) -> None:
    """Every branch (valid or not) is an exact solution of the unconstrained FK."""
    rng = np.random.default_rng(3)
    targets = _ring(rng.uniform(0.45, 0.75, 20), rng.uniform(-np.pi, np.pi, 20), 0.05)
    R = topdown_rotation(rng.uniform(-np.pi, np.pi, 20))
    q_all, reach = LBRClosedForm.of(kin7).solve(targets, R)
    assert q_all.shape == (20, len(BRANCHES), 7) and reach.all()
    pos, mat = kin7.fk(q_all)
    assert np.max(np.linalg.norm(pos - targets[:, None], axis=-1)) < 1e-9
    assert np.max(rotation_angle(mat, R[:, None])) < 1e-6
    assert np.all(q_all[..., 2] == 0.0)  # joint3 fixed


def test_reach_is_the_band_joint4_allows(kin7) -> None:
    """Horizontal distance 0.40 .. 0.7975 m at yaw 0 on the +x axis (the ik module docstring)."""
    targets = _ring(np.array([0.30, 0.395, 0.405, 0.79, 0.80, 1.0]), np.zeros(6), 0.012)
    _, reach = LBRClosedForm.of(kin7).solve(targets, topdown_rotation(np.zeros(6)))
    assert reach.tolist() == [False, False, True, True, False, False]


def test_a_robot_without_lbr_lengths_has_no_closed_form() -> None:
    generic = dataclasses.replace(get_robot("iiwa7"), name="generic", lbr_lengths_m=None)
    assert LBRClosedForm.of(ArmKinematics(generic)) is None
