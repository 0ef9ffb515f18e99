"""The 3D level's assembly graph (``frames3d``) as model inputs: :class:`~agents.graph_data.AssemblyTensors` of an
:class:`~asp_gym.assembly3d.Assembly3D`.

The graph is :class:`asp_gym.graph3d.AssemblyGraph3D` (the thesis's outlook, Sec. 7.2, item 1): six surfaces per
part (the faces of its bounding box), the relation matrix in 3D (1 same part, -1 orthogonal, the distance [m]
between parallel face planes, 0 self) and the axis of every parallel pair. :func:`tensors_from_assembly3d` adds
the geometry in the robot base frame, in SI units (read with ``FeatureConfig(level="frames3d")``):

* per part ``[radius, x, y, z]`` [m] of the bounding-box centre and the rotation matrix (9, row-major)
  (:func:`asp_gym.envs.observation3d.part_pose_m`, as ``AssemblySeq3D-v0`` observes it);
* per surface the outward normal (3) and the face centre (3) [m];
* per surface pair ``[touching, overlap_a, overlap_b]``: parallel faces of different parts, their rectangles'
  overlap [m] along the plane's two axes (x, y, z order) and whether the two faces touch (opposite normals in
  one plane, positive overlap);
* per part whether it rests on the table top (``Assembly3D.on_table``);
* the stability facts (:func:`asp_gym.stability.stability_facts`, pure geometry, no simulator) from which
  :func:`state_status` gives each state's per-part ``[stable, held]`` flags.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from asp_gym.assembly3d import Assembly3D
from asp_gym.envs.observation3d import part_pose_m
from asp_gym.geometry import base_pose
from asp_gym.graph3d import AssemblyGraph3D
from asp_gym.stability import stability_facts

__all__ = ["tensors_from_assembly3d", "surface_pose_3d_m", "surface_contact_3d_m", "state_status"]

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
    """(M, M, 3) float32 ``[touching, overlap_a, overlap_b]`` (module docstring); zeros for orthogonal pairs,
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


def tensors_from_assembly3d(assembly: Assembly3D, robot=None, stability=None):
    """The :class:`~agents.graph_data.AssemblyTensors` of a 3D assembly (``level="frames3d"``).

    :param robot: the robot whose base frame the poses use (None: the default robot).
    :param stability: the assembly's :class:`~asp_gym.stability.StabilityFacts` (e.g. a record's
        ``table.stability``; None: computed from the assembly).
    """
    from agents.graph_data import AssemblyTensors

    if not isinstance(assembly, Assembly3D):
        raise TypeError(f"tensors_from_assembly3d: expected an Assembly3D, got {type(assembly).__name__}")
    g = AssemblyGraph3D.from_assembly(assembly)
    pose = part_pose_m(assembly, robot).astype(np.float64)
    radius = np.hypot(pose[:, 0], pose[:, 1])
    ws = np.column_stack([radius, pose[:, :3], pose[:, 3:]]).astype(np.float32)
    return AssemblyTensors(
        part_type=torch.as_tensor(np.array(g.part_type, dtype=np.int64)),
        surface_type=torch.as_tensor(np.array(g.surface_type, dtype=np.int64)),
        surface_part=torch.as_tensor(np.array(g.surface_part, dtype=np.int64)),
        relation=torch.as_tensor(np.array(g.relation, dtype=np.float32)),
        workspace_m=torch.as_tensor(ws),
        surface_workspace_m=torch.as_tensor(surface_pose_3d_m(assembly, robot)),
        contact_m=torch.as_tensor(surface_contact_3d_m(assembly)),
        relation_axis=torch.as_tensor(np.array(g.relation_axis, dtype=np.int64)),
        on_table=torch.as_tensor(np.array(assembly.on_table, dtype=bool)),
        stability=stability if stability is not None else stability_facts(assembly),
    )


def state_status(assemblies: Sequence, graph_index: Tensor, states: Tensor, num_parts: int) -> Tensor:
    """(B, num_parts, 2) float32 ``[stable, held]`` of every part in each state (0 for unplaced parts): a placed
    part is held when its cluster is held (:meth:`asp_gym.stability.StabilityFacts.held_parts`), else stable.

    :param assemblies: the batch's :class:`~agents.graph_data.AssemblyTensors` (3D: with ``stability``).
    :param graph_index: (B,) the assembly of each state; :param states: (B,) bitmask states.
    """
    from agents.graph_data import state_flags

    gi = [int(g) for g in graph_index.reshape(-1).tolist()]
    st = [int(s) for s in states.reshape(-1).tolist()]
    held = [assemblies[g].stability.held_parts(s) if s else 0 for g, s in zip(gi, st, strict=True)]
    held_t = torch.as_tensor(held, dtype=torch.long)
    st_t = torch.as_tensor(st, dtype=torch.long)
    return torch.stack([state_flags(st_t & ~held_t, num_parts), state_flags(held_t, num_parts)], dim=-1)
