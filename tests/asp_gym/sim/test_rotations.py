"""Rotation helpers (asp_gym/sim/rotations.py), against known values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asp_gym.sim.rotations import rotation_angle, rotation_vector, topdown_rotation, wrap_angle


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_topdown_rotation_known_values() -> None:
    np.testing.assert_array_equal(topdown_rotation(0.0), np.diag([1.0, -1.0, -1.0]))
    R = topdown_rotation(np.array([[0.3, -2.0]]))
    assert R.shape == (1, 2, 3, 3)
    np.testing.assert_allclose(R[0, 0][:, 0], [math.cos(0.3), math.sin(0.3), 0])  # tcp x
    np.testing.assert_allclose(R[0, 0][:, 2], [0, 0, -1])  # approach down
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(R), 1.0)


def test_wrap_angle_known_values() -> None:
    a = np.array([0.0, math.pi, -math.pi, 3 * math.pi / 2, -7.0, 2 * math.pi])
    np.testing.assert_allclose(wrap_angle(a), [0.0, -math.pi, -math.pi, -math.pi / 2, -7.0 + 2 * math.pi, 0.0],
                               atol=1e-15)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 0.4, 2.0, math.pi - 1e-7, math.pi])
def test_rotation_angle_and_vector_of_a_turn_about_z(angle) -> None:
    R = _rz(angle)
    assert rotation_angle(np.eye(3), R) == pytest.approx(angle, abs=1e-9)
    v = rotation_vector(R)
    assert np.linalg.norm(v) == pytest.approx(angle, abs=1e-7)
    if angle > 1e-6:
        np.testing.assert_allclose(np.abs(v / np.linalg.norm(v)), [0, 0, 1], atol=1e-6)


def test_rotation_vector_of_a_half_turn_about_a_tilted_axis() -> None:
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + 2 * K @ K  # Rodrigues at angle pi
    v = rotation_vector(R)
    np.testing.assert_allclose(np.abs(v), math.pi * axis, atol=1e-9)
