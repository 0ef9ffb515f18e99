"""The geometric inputs of the 3D level's surfaces (``frames3d``), in SI units, from an
:class:`~asp_gym.assembly3d.Assembly3D`: the 3D analogue of the flat level's surface poses and contacts in
:mod:`asp_gym.geometry`.

* per surface the outward normal (3) and the face centre (3) [m] in the robot base frame
  (:func:`surface_pose_3d_m`);
* per surface pair ``[touching, overlap_a, overlap_b]`` (:func:`surface_contact_3d_m`): parallel faces of different
  parts, their rectangles' overlap [m] along the plane's two axes (x, y, z order) and whether the two faces touch
  (opposite normals in one plane, positive overlap).

Behaviour cloning reads them through :func:`agents.assembly_tensors.tensors_from_assembly3d`, the RL observation
through :mod:`agents.rl.inputs3d`: the same arrays, bit for bit.
"""

from __future__ import annotations

import numpy as np

from asp_gym.assembly3d import Assembly3D
from asp_gym.geometry import base_pose

__all__ = ["surface_pose_3d_m", "surface_contact_3d_m"]

_AXIS = {"x": 0, "y": 1, "z": 2}
_MM_PER_M = 1000.0
_TOUCH_MM = 1e-3  # two face planes closer than this [mm] are one plane


def surface_pose_3d_m(assembly: Assembly3D, robot=None) -> np.ndarray:
    """(M, 6) float32 ``[nx, ny, nz, x, y, z]``: each surface's outward normal and face centre [m] in the
    robot base frame (``robot``: a :class:`~asp_gym.sim.RobotSpec` or name; None: the default robot)."""
    spec = robot
    if robot is None or isinstance(robot, str):
        from asp_gym.sim.robot import get_robot

        spec = get_robot(robot)
    pose = base_pose(spec)
    to_base = pose.rotation_to_base()
    rows = []
    for f in assembly.surfaces:
        k = _AXIS[f.normal[1]]
        normal = np.zeros(3)
        normal[k] = 1.0 if f.normal[0] == "+" else -1.0
        centre = np.zeros(3)
        centre[k] = f.offset_mm
        others = [a for a in range(3) if a != k]
        centre[others[0]] = 0.5 * (f.rect_mm[0] + f.rect_mm[1])
        centre[others[1]] = 0.5 * (f.rect_mm[2] + f.rect_mm[3])
        rows.append(np.concatenate([to_base @ normal, centre / _MM_PER_M]))
    out = np.asarray(rows, dtype=np.float64).reshape(-1, 6)
    bx, by = pose.to_base(out[:, 3], out[:, 4])
    out[:, 3], out[:, 4] = bx, by
    out[:, 5] -= float(spec.base_pos_m[2])
    return np.round(out, 12).astype(np.float32)


def surface_contact_3d_m(assembly: Assembly3D) -> np.ndarray:
    """(M, M, 3) float32 ``[touching, overlap_a, overlap_b]`` (the module docstring); zeros for orthogonal pairs,
    pairs of the same part and the diagonal."""
    surfs = assembly.surfaces
    m = len(surfs)
    part = np.array([f.part for f in surfs])
    axis = np.array([_AXIS[f.normal[1]] for f in surfs])
    sign = np.array([1.0 if f.normal[0] == "+" else -1.0 for f in surfs])
    offset = np.array([f.offset_mm for f in surfs], dtype=np.float64)
    rect = np.array([f.rect_mm for f in surfs], dtype=np.float64)  # (M, 4) lo, hi, lo, hi
    ov_a = np.minimum(rect[:, None, 1], rect[None, :, 1]) - np.maximum(rect[:, None, 0], rect[None, :, 0])
    ov_b = np.minimum(rect[:, None, 3], rect[None, :, 3]) - np.maximum(rect[:, None, 2], rect[None, :, 2])
    pair = (axis[:, None] == axis[None, :]) & (part[:, None] != part[None, :])
    ov_a = np.where(pair, np.clip(ov_a, 0.0, None), 0.0)
    ov_b = np.where(pair, np.clip(ov_b, 0.0, None), 0.0)
    touching = pair & (sign[:, None] != sign[None, :]) & (np.abs(offset[:, None] - offset[None, :]) < _TOUCH_MM) \
        & (ov_a > 0) & (ov_b > 0)
    out = np.zeros((m, m, 3), dtype=np.float64)
    out[..., 0] = touching
    out[..., 1] = ov_a / _MM_PER_M
    out[..., 2] = ov_b / _MM_PER_M
    return np.round(out, 9).astype(np.float32)
