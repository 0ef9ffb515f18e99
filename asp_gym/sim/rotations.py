"""Rotation helpers of the top-down IK: the top-down tool frame, angle wrapping, rotation angle and vector."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["topdown_rotation", "wrap_angle", "rotation_angle", "rotation_vector"]


def topdown_rotation(yaws_rad: np.ndarray) -> np.ndarray:
    """World rotation matrices ``(..., 3, 3)`` (columns = tcp x, y, z axes) of top-down grasps."""
    yaws = np.asarray(yaws_rad, dtype=np.float64)
    c, s = np.cos(yaws), np.sin(yaws)
    R = np.zeros(yaws.shape + (3, 3))
    R[..., 0, 0] = c
    R[..., 1, 0] = s
    R[..., 0, 1] = s
    R[..., 1, 1] = -c
    R[..., 2, 2] = -1.0
    return R


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles [rad] wrapped to [-pi, pi)."""
    return a - (2.0 * np.pi) * np.floor((a + np.pi) * (0.5 / np.pi))


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle [rad] of the rotation between ``R_a`` and ``R_b`` (both ``(..., 3, 3)``), robust near 0."""
    Re = np.swapaxes(R_a, -1, -2) @ R_b
    v0 = Re[..., 2, 1] - Re[..., 1, 2]
    v1 = Re[..., 0, 2] - Re[..., 2, 0]
    v2 = Re[..., 1, 0] - Re[..., 0, 1]
    cos = 0.5 * (Re[..., 0, 0] + Re[..., 1, 1] + Re[..., 2, 2] - 1.0)
    return np.arctan2(0.5 * np.sqrt(v0 * v0 + v1 * v1 + v2 * v2), cos)


def rotation_vector(Re: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle [rad]) of one rotation matrix ``Re`` ``(3, 3)``."""
    vee = 0.5 * np.array([Re[2, 1] - Re[1, 2], Re[0, 2] - Re[2, 0], Re[1, 0] - Re[0, 1]])
    s = float(np.linalg.norm(vee))
    c = 0.5 * (Re[0, 0] + Re[1, 1] + Re[2, 2] - 1.0)
    angle = math.atan2(s, c)
    if s > 1e-9:
        return vee * (angle / s)
    if c > 0.0:
        return vee  # identity (first order)
    # angle ~ pi: axis from the largest column of (Re + I) / 2
    B = 0.5 * (Re + np.eye(3))
    k = int(np.argmax(np.diag(B)))
    axis = B[:, k] / math.sqrt(max(B[k, k], 1e-12))
    return axis * math.pi
