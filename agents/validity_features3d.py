"""Inputs of the 3D learned validity model (:mod:`agents.validity_model3d`): every grasp of every part, and
every other part and holder seen from that grasp, from the part poses alone (no simulator).

The grasps are the level's own (:func:`asp_gym.sim.motion3d.grasps_for`, pure geometry: the same list and order
as the checker's variant slots). For grasp ``k`` of part ``a`` with target tcp ``p`` and tool rotation ``R``
(:func:`asp_gym.sim.motion3d.grasp_frame`):

* ``reach`` (N, K, :data:`REACH_DIM`): ``p`` in the robot base frame (x, y, z, xy distance; lengths in
  ``reach_unit_m``), the azimuth (sin, cos), ``R`` in the base frame (9, row-major), part type one-hot, approach
  side one-hot, offset along the part [dm], flip, the part's world extents [dm];
* ``pair`` (N, K, N, :data:`PAIR_DIM`): other part ``j``'s collision boxes (at most two: the bracket's L) in the
  tool frame (centre and half-sizes in ``pair_unit_m``, the second box's presence), the held part's bounding
  box in the tool frame, ``j``'s centre in the base frame, both types one-hot, the side one-hot, ``p`` and the
  approach direction in the base frame;
* ``hold`` (N, K, N, :data:`PAIR_DIM`): the same with ``j``'s boxes replaced by the volume of the holder that
  grips ``j`` (:func:`asp_gym.sim.scene3d.holder_box_mm`).

Contact facts (``neighbours``, ``grounded``) are geometry, as the checker computes them
(:func:`asp_gym.sim.facts3d.support_facts3d`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from asp_gym.geometry import base_pose
from asp_gym.parts import FRAME_PART_TYPES
from asp_gym.sim.facts3d import support_facts3d
from asp_gym.sim.motion3d import SIDES, PartPose, grasp_frame, grasps_for
from asp_gym.sim.scene3d import holder_box_mm

__all__ = ["GraspFeatures3D", "grasp_features3d", "REACH_DIM", "PAIR_DIM", "MAX_VARIANTS_3D"]

_T = len(FRAME_PART_TYPES)
_S = len(SIDES)
MAX_VARIANTS_3D = _S * 3 * 2
"""At most 5 approach sides x 3 offsets x 2 tool yaws grasps per part."""
REACH_DIM = 4 + 2 + 9 + _T + _S + 1 + 1 + 3
"""Per-grasp inputs (module docstring)."""
PAIR_DIM = 2 * 6 + 1 + 6 + 3 + 2 * _T + _S + 3 + 3
"""Per (grasp, other part or holder) inputs (module docstring)."""
_DM = 100.0  # mm per decimetre


@dataclass
class GraspFeatures3D:
    """Inputs of one assembly: ``reach`` (N, K, REACH_DIM), ``pair`` and ``hold`` (N, K, N, PAIR_DIM),
    ``variant_mask`` (N, K) real grasp slots, and the exact contact facts ``neighbours`` (N,), ``grounded`` (N,)."""

    reach: Tensor
    pair: Tensor
    hold: Tensor
    variant_mask: Tensor
    neighbours: np.ndarray
    grounded: np.ndarray


def _base_transform(robot) -> tuple[np.ndarray, np.ndarray]:
    """(rotation world -> base (3, 3), base origin in the world [mm])."""
    spec = robot
    if robot is None or isinstance(robot, str):
        from asp_gym.sim.robot import get_robot

        spec = get_robot(robot)
    return base_pose(spec).rotation_to_base(), np.asarray(spec.base_pos_m, dtype=np.float64) * 1000.0


def _boxes(pose: PartPose) -> np.ndarray:
    """(2, 2, 3) [mm]: up to two collision boxes as (centre, half-sizes); a missing second box is zeros."""
    out = np.zeros((2, 2, 3))
    for i, b in enumerate(pose.boxes_mm[:2]):
        lo, hi = np.array(b[0::2]), np.array(b[1::2])
        out[i] = ((lo + hi) / 2.0, (hi - lo) / 2.0)
    return out


def _holder(pose: PartPose) -> np.ndarray:
    b = holder_box_mm(pose)
    lo, hi = np.array(b[0::2]), np.array(b[1::2])
    out = np.zeros((2, 2, 3))
    out[0] = ((lo + hi) / 2.0, (hi - lo) / 2.0)
    return out


def _in_tool(boxes: np.ndarray, p_mm: np.ndarray, R: np.ndarray, unit_mm: float) -> np.ndarray:
    """(N, 12) boxes (N, 2, 2, 3) seen from the tool: centre R^T (c - p) and half-sizes |R^T| h, per box."""
    c = (boxes[:, :, 0] - p_mm) @ R  # (N, 2, 3): rows are R^T (c - p)
    h = boxes[:, :, 1] @ np.abs(R)
    present = (boxes[:, :, 1] > 0).any(axis=2, keepdims=True)
    return (np.concatenate([c, h], axis=2) * present / unit_mm).reshape(len(boxes), 12)


def grasp_features3d(assembly, max_opening_mm: float = 85.0, robot=None, *, reach_unit_m: float = 1.0,
                     pair_unit_m: float = 0.1) -> GraspFeatures3D:
    """The model's inputs for an :class:`~asp_gym.assembly3d.Assembly3D` (module docstring), grasps for a
    gripper of stroke ``max_opening_mm`` [mm] and poses in ``robot``'s base frame (None: the default robot).

    :param reach_unit_m: unit [m] of the grasp-pose lengths; :param pair_unit_m: of the part-pair lengths.
    """
    poses = tuple(PartPose.of(p) for p in assembly.parts)
    n, k_max = len(poses), MAX_VARIANTS_3D
    rot, origin = _base_transform(robot)
    ru, pu = reach_unit_m * 1000.0, pair_unit_m * 1000.0
    types = np.eye(_T)[[int(p.type) for p in assembly.parts]]
    boxes = np.stack([_boxes(p) for p in poses])  # (N, 2, 2, 3)
    holders = np.stack([_holder(p) for p in poses])
    centres_b = (boxes[:, 0, 0] - origin) @ rot.T / pu  # (N, 3) first box centre in the base frame
    hcentres_b = (holders[:, 0, 0] - origin) @ rot.T / pu
    reach = np.zeros((n, k_max, REACH_DIM), np.float32)
    pair = np.zeros((n, k_max, n, PAIR_DIM), np.float32)
    hold = np.zeros((n, k_max, n, PAIR_DIM), np.float32)
    vmask = np.zeros((n, k_max), bool)
    for a, pose in enumerate(poses):
        bbox = np.array([[pose.centre_mm, pose.extents_mm / 2.0], [np.zeros(3), np.zeros(3)]])[None]
        for k, g in enumerate(grasps_for(pose, max_opening_mm)):
            p_m, R = grasp_frame(pose, g)
            p_mm = np.asarray(p_m) * 1000.0
            pb = rot @ (p_mm - origin)
            Rb = rot @ R
            side = np.eye(_S)[SIDES.index(g.side)]
            az = np.arctan2(pb[1], pb[0])
            reach[a, k] = np.concatenate([pb / ru, [np.hypot(pb[0], pb[1]) / ru, np.sin(az), np.cos(az)],
                                          Rb.reshape(-1), types[a], side, [g.offset_mm / _DM, float(g.flip)],
                                          pose.extents_mm / _DM])
            vmask[a, k] = True
            held = _in_tool(bbox, p_mm, R, pu)[0, :6]
            common = np.concatenate([held, types[a], side, pb / ru, Rb[:, 2]])
            for out, vol, cen in ((pair, boxes, centres_b), (hold, holders, hcentres_b)):
                rows = out[a, k]
                t = _in_tool(vol, p_mm, R, pu)
                rows[:, :12] = t
                rows[:, 12] = (vol[:, 1, 1] > 0).any(axis=1)
                rows[:, 13:19] = common[:6]
                rows[:, 19:22] = cen
                rows[:, 22:22 + _T] = types[a]
                rows[:, 22 + _T:22 + 2 * _T] = types
                rows[:, 22 + 2 * _T:] = common[6 + _T:]
                rows[a] = 0.0
    nb, grounded = support_facts3d(assembly, poses)
    return GraspFeatures3D(torch.from_numpy(reach), torch.from_numpy(pair), torch.from_numpy(hold),
                           torch.from_numpy(vmask), np.asarray(nb, dtype=np.int64), np.asarray(grounded, dtype=bool))

