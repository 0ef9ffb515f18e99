"""Where the camera and the arm stand in a picture of an assembly: :func:`framing_camera` (a free camera that keeps
given points in view) and :func:`parked_arm` (the arm turned away from the parts). Shared by every renderer
(:mod:`asp_gym.sim.render`, :mod:`~asp_gym.sim.render3d`, :mod:`~asp_gym.sim.highlight`, the animations);
it imports none of them."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from asp_gym.sim.robot import RobotSpec, get_robot

__all__ = ["framing_camera", "parked_arm"]

HOME_TAIL = (math.radians(30.0), 0.0, math.radians(-90.0), 0.0, math.radians(60.0), 0.0)
"""Joints 2-7 of the robots' ``home`` keyframe [rad]."""


def framing_camera(
    points_m: np.ndarray,
    *,
    azimuth_deg: float,
    elevation_deg: float,
    aspect: float,
    fovy_deg: float = 45.0,
    margin: float = 1.1,
) -> mujoco.MjvCamera:
    """A free camera that looks at the centre of the bounding box of ``points_m`` from the direction
    (``azimuth_deg``, ``elevation_deg``) (MuJoCo's free-camera angles [deg]; negative elevation looks
    down), at the smallest distance that keeps every point inside the view, times ``margin``.

    :param points_m: world points (N, 3) [m] that must be in view.
    :param aspect: frame width / height.
    :param fovy_deg: vertical field of view [deg] (MuJoCo's default, kept by the scene templates).
    :param margin: distance factor (> 1 leaves a border).
    """
    pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
    lookat = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    right = np.cross(forward, up)
    rel = pts - lookat
    tan_v = math.tan(math.radians(fovy_deg) / 2)
    tan_h = tan_v * float(aspect)
    depth = rel @ forward  # along the view direction, from the look-at point
    # A point at depth z in front of the camera is in view when |x| <= tan_h z and |y| <= tan_v z, with
    # z = distance + depth.
    need = np.maximum(np.abs(rel @ right) / tan_h, np.abs(rel @ up) / tan_v) - depth
    cam = mujoco.MjvCamera()
    cam.lookat[:] = lookat
    cam.distance = float(max(need.max(), 1e-3) * margin)
    cam.azimuth = float(azimuth_deg)
    cam.elevation = float(elevation_deg)
    return cam


def parked_arm(assembly: Any, robot: RobotSpec | str | None = None) -> np.ndarray:
    """Arm joints (7,) [rad] of the ``home`` pose turned about joint 1 to point away from the assembly,
    so that the arm does not hide the parts (joint 1 kept within +-165 deg)."""
    spec = get_robot(robot)
    cx = float(np.mean([p.x_mm for p in assembly.parts])) / 1000.0
    cy = float(np.mean([p.y_mm for p in assembly.parts])) / 1000.0
    bearing = math.atan2(cy - spec.base_pos_m[1], cx - spec.base_pos_m[0]) - math.radians(spec.base_yaw_deg)
    away = (bearing + 2 * math.pi) % (2 * math.pi) - math.pi  # bearing + 180 deg, wrapped to [-pi, pi)
    limit = math.radians(165.0)
    return np.array([min(max(away, -limit), limit), *HOME_TAIL])
