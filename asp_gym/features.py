"""Geometry features of an assembly for learners: where parts and faces are relative to the robot, and
how the faces of two parts meet. Units are in the names.

The assembly graph (:mod:`asp_gym.graph`) is invariant to moving the whole assembly, but reachability and
arm collisions are not: they depend on where each part lies in the robot's base frame. These functions
give that information, for the robot that labelled the data (its base position and yaw; see
:class:`asp_gym.sim.RobotSpec`):

* :func:`part_workspace_cm`: each part centre ``[radius, x, y]`` [cm] in the robot base frame (the env's
  ``part_workspace`` observation);
* :func:`surface_workspace_m`: each surface's outward normal ``[nx, ny]`` and face centre ``[x, y]`` [m] in
  the base frame;
* :func:`surface_contact_cm`: for every surface pair, whether the faces touch and where they overlap [cm]
  (invariant to rotating the assembly, like the relation value);
* :func:`geometry_from_part_workspace`: the part footprints and faces rebuilt from an observation's
  ``part_workspace`` and graph arrays (for learners that see only observations).

``robot`` arguments take a :class:`~asp_gym.sim.RobotSpec`, a registered robot name, or None (the default
robot, ``"iiwa7"``, whose base is at the world origin with yaw 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "base_pose",
    "part_workspace_cm",
    "surface_workspace_m",
    "surface_contact_cm",
    "geometry_from_part_workspace",
    "FootprintGeometry",
]

_NORMALS = {"+x": (1.0, 0.0), "-x": (-1.0, 0.0), "+y": (0.0, 1.0), "-y": (0.0, -1.0)}
_LONG_FACE_TYPES = {1, 3}  # short-profile-long, long-profile-long


def base_pose(robot=None) -> tuple[tuple[float, float], float]:
    """``((x_m, y_m), yaw_deg)`` of the robot's base in the world."""
    if robot is None or isinstance(robot, str):
        from asp_gym.sim.robot import get_robot

        robot = get_robot(robot)
    return (float(robot.base_pos_m[0]), float(robot.base_pos_m[1])), float(robot.base_yaw_deg)


def _to_base(x_m: np.ndarray, y_m: np.ndarray, robot) -> tuple[np.ndarray, np.ndarray]:
    (bx, by), yaw = base_pose(robot)
    c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    dx, dy = x_m - bx, y_m - by
    return c * dx + s * dy, -s * dx + c * dy


def part_workspace_cm(assembly, robot=None) -> np.ndarray:
    """(N, 3) float32 ``[radius_cm, x_cm, y_cm]`` of each part centre in the robot base frame."""
    x = np.array([p.x_mm for p in assembly.parts], dtype=np.float64) / 1000.0
    y = np.array([p.y_mm for p in assembly.parts], dtype=np.float64) / 1000.0
    bx, by = _to_base(x, y, robot)
    out = np.stack([np.hypot(bx, by), bx, by], axis=1) * 100.0
    return out.astype(np.float32).reshape(len(assembly.parts), 3)


def surface_workspace_m(assembly, robot=None) -> np.ndarray:
    """(M, 4) float32 ``[nx, ny, x_m, y_m]`` per surface: outward normal and face centre, robot base frame."""
    (_, _), yaw = base_pose(robot)
    c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    out = np.zeros((len(assembly.surfaces), 4), dtype=np.float32)
    for k, surf in enumerate(assembly.surfaces):
        p = assembly.parts[surf.part]
        fp = p.footprint_mm
        nx, ny = _NORMALS[surf.normal]
        cx = (fp[1] if nx > 0 else fp[0]) if nx else p.x_mm
        cy = (fp[3] if ny > 0 else fp[2]) if ny else p.y_mm
        bx, by = _to_base(np.array(cx / 1000.0), np.array(cy / 1000.0), robot)
        out[k] = (c * nx + s * ny, -s * nx + c * ny, float(bx), float(by))
    return out


def surface_contact_cm(assembly) -> np.ndarray:
    """(M, M, 4) float32 ``[facing, overlap_cm, lo_cm, hi_cm]`` of every surface pair.

    For parallel faces i, j of different parts: ``overlap_cm`` is the length of the common part of their
    spans along the face direction, ``lo_cm``/``hi_cm`` its ends relative to the centre of face i, measured
    along face i's tangent (its outward normal turned by +90 degrees, so the values do not change when
    the assembly is rotated); ``facing`` is 1 when the normals are opposite and each face lies in front of
    the other (e.g. two touching faces). All zero for orthogonal faces, faces of the same part and
    disjoint spans. The relation value alone cannot tell touching faces from coplanar faces side by side,
    nor where a neighbour meets a face (which decides whether it is in the way of the gripper's fingers).
    """
    surfs = assembly.surfaces
    m = len(surfs)
    out = np.zeros((m, m, 4), dtype=np.float32)
    spans = []
    for surf in surfs:
        fp = assembly.parts[surf.part].footprint_mm
        # span along the face's horizontal direction: y for +-x faces, x for +-y faces
        spans.append((fp[2], fp[3]) if surf.normal in ("+x", "-x") else (fp[0], fp[1]))
    for i, si in enumerate(surfs):
        ni = _NORMALS[si.normal]
        tangent = (-ni[1], ni[0])  # normal turned by +90 degrees
        t_sign = tangent[0] + tangent[1]  # +1 or -1 along the world axis of the span
        centre = 0.5 * (spans[i][0] + spans[i][1])
        for j, sj in enumerate(surfs):
            if i == j or si.part == sj.part:
                continue
            nj = _NORMALS[sj.normal]
            if ni[0] * nj[0] + ni[1] * nj[1] == 0:
                continue  # orthogonal
            lo, hi = max(spans[i][0], spans[j][0]), min(spans[i][1], spans[j][1])
            if hi - lo <= 1e-6:
                continue
            a, b = sorted(((lo - centre) * t_sign, (hi - centre) * t_sign))
            out[i, j, 1:] = ((hi - lo) / 10.0, a / 10.0, b / 10.0)
            sign = 1.0 if si.normal[0] == "+" else -1.0
            ahead = (sj.offset_mm - si.offset_mm) * sign >= -1e-6  # face j lies in front of face i
            if ni == (-nj[0], -nj[1]) and ahead:
                out[i, j, 0] = 1.0
    return out


@dataclass(frozen=True)
class _FootprintPart:
    x_mm: float
    y_mm: float
    footprint_mm: tuple[float, float, float, float]


@dataclass(frozen=True)
class _FootprintSurface:
    part: int
    normal: str
    offset_mm: float


@dataclass(frozen=True)
class FootprintGeometry:
    """Part footprints and faces in the world frame (duck-types :class:`~asp_gym.assembly.Assembly` for
    the functions of this module)."""

    parts: tuple[_FootprintPart, ...]
    surfaces: tuple[_FootprintSurface, ...]


def geometry_from_part_workspace(part_workspace: np.ndarray, part_type: np.ndarray, surface_type: np.ndarray,
                                 surface_part: np.ndarray, relation: np.ndarray, robot=None) -> FootprintGeometry:
    """Footprints and faces (world frame) from an observation's ``part_workspace`` [cm] and graph arrays.

    The positions are turned back from the robot base frame into the world with ``robot``'s base pose,
    so the result holds for any robot. Surfaces are numbered clockwise from each part's top face (world
    +y), so a profile's faces are +y, +x, -y, -x and its first face's type says whether it lies along x;
    a bracket's two lateral faces are +-y or +-x, told apart by their relation to a profile's +y face
    (orthogonal: +-x).
    """
    from asp_gym.parts import PART_DIMS, PartType

    (bx, by), yaw = base_pose(robot)
    c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    ws = np.asarray(part_workspace, dtype=np.float64)
    first: dict[int, int] = {}
    for k, p in enumerate(surface_part):
        first.setdefault(int(p), k)
    top_faces = [first[i] for i in range(len(part_type))
                 if int(part_type[i]) != int(PartType.ANGLE_BRACKET) and i in first]
    parts, surfaces = [], []
    for i, t in enumerate(part_type):
        d = PART_DIMS[PartType(int(t))]
        lx, ly = ws[i, 1] / 100.0, ws[i, 2] / 100.0  # base frame [m]
        x = (bx + c * lx - s * ly) * 1000.0
        y = (by + s * lx + c * ly) * 1000.0
        k0 = first.get(i, 0)
        if int(t) == int(PartType.ANGLE_BRACKET):
            along_x_faces = bool(top_faces) and relation[k0, top_faces[0]] == -1.0  # lateral faces are +-x
            normals = ("+x", "-x") if along_x_faces else ("+y", "-y")
            ex, ey = d.length_mm / 2, d.width_mm / 2
        else:
            along_x = int(surface_type[k0]) in _LONG_FACE_TYPES  # the top face is a long face
            normals = ("+y", "+x", "-y", "-x")
            ex, ey = (d.length_mm / 2, d.width_mm / 2) if along_x else (d.width_mm / 2, d.length_mm / 2)
        fp = (x - ex, x + ex, y - ey, y + ey)
        parts.append(_FootprintPart(x, y, fp))
        for nrm in normals:
            surfaces.append(_FootprintSurface(i, nrm, {"+x": fp[1], "-x": fp[0], "+y": fp[3], "-y": fp[2]}[nrm]))
    return FootprintGeometry(tuple(parts), tuple(surfaces))

