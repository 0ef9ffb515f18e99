"""Geometry of an assembly for learners, in SI units: where parts and faces are relative to the robot,
how the faces of two parts meet, and the robot's base frame. Lengths are in metres [m], angles in
radians [rad]; units are also in the names.

Parts and assembly files give positions in millimetres (the file format, :mod:`asp_gym.parts`); this
module is the one place where they become metres, and the one place that writes the base-frame
transform (:class:`BasePose`). Models that want other numbers (the networks trained on centimetres, the
validity model on decimetres) scale the metres themselves, with a unit named in their config
(:class:`agents.features.FeatureConfig`, :class:`agents.validity_model.ValidityModelConfig`).

The assembly graph (:mod:`asp_gym.graph`) is invariant to moving the whole assembly, but reachability and
arm collisions are not: they depend on where each part lies in the robot's base frame. These functions
give that information, for the robot that labelled the data (its base position and yaw; see
:class:`asp_gym.sim.RobotSpec`):

* :func:`part_workspace_m`: each part centre ``[radius, x, y]`` [m] in the robot base frame (the env's
  ``part_workspace`` observation);
* :func:`surface_workspace_m`: each surface's outward normal ``[nx, ny]`` and face centre ``[x, y]`` [m] in
  the base frame;
* :func:`surface_contact_m`: for every surface pair, whether the faces touch and where they overlap [m]
  (invariant to rotating the assembly, like the relation value);
* :func:`surface_offsets_m`: each face plane's world coordinate along its normal axis [m] (the distances
  of the graph's relation matrix);
* :func:`geometry_from_part_workspace`: the part footprints and faces rebuilt from an observation's
  ``part_workspace`` [m] and graph arrays (for learners that see only observations).

``robot`` arguments take a :class:`~asp_gym.sim.RobotSpec`, a registered robot name, or None (the default
robot, ``"iiwa7"``, whose base is at the world origin with yaw 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from asp_gym.sim.robot import RobotSpec

__all__ = [
    "BasePose",
    "base_pose",
    "part_centres_m",
    "part_workspace_m",
    "surface_offsets_m",
    "surface_workspace_m",
    "surface_contact_m",
    "geometry_from_part_workspace",
    "FootprintGeometry",
    "MAX_DISTANCE_M",
]

MAX_DISTANCE_M = 4.0
"""Upper bound of any distance on the table [m] (the table diagonal), used for observation space bounds."""

_MM_PER_M = 1000.0  # the one conversion of the parts' millimetres (divided by: correctly rounded)
_NORMALS = {"+x": (1.0, 0.0), "-x": (-1.0, 0.0), "+y": (0.0, 1.0), "-y": (0.0, -1.0)}
_LONG_FACE_TYPES = {1, 3}  # short-profile-long, long-profile-long


@dataclass(frozen=True)
class BasePose:
    """The robot base in the world frame: position ``(x_m, y_m)`` [m] and yaw ``yaw_rad`` [rad].

    The base frame has its origin at the base, x along the base's yaw; :meth:`to_base` and
    :meth:`to_world` are the transform between it and the world (the only one in the code base).
    """

    x_m: float
    y_m: float
    yaw_rad: float

    def to_base(self, x_m: ArrayLike, y_m: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """World points ``(x, y)`` [m] (scalars or arrays) in the base frame [m]."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        dx, dy = np.asarray(x_m, dtype=np.float64) - self.x_m, np.asarray(y_m, dtype=np.float64) - self.y_m
        return c * dx + s * dy, -s * dx + c * dy

    def to_world(self, x_m: ArrayLike, y_m: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Base-frame points ``(x, y)`` [m] in the world frame [m] (inverse of :meth:`to_base`)."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        lx, ly = np.asarray(x_m, dtype=np.float64), np.asarray(y_m, dtype=np.float64)
        return self.x_m + c * lx - s * ly, self.y_m + s * lx + c * ly

    def rotation_to_base(self) -> np.ndarray:
        """(3, 3) float64 rotation of world vectors into the base frame (about z by ``-yaw``; 3D callers)."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])

    def rotate_to_base(self, vx: ArrayLike, vy: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """World directions ``(vx, vy)`` (unitless) in the base frame (rotation only)."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return c * np.asarray(vx) + s * np.asarray(vy), -s * np.asarray(vx) + c * np.asarray(vy)


def base_pose(robot: RobotSpec | str | None = None) -> BasePose:
    """The :class:`BasePose` of ``robot``'s base in the world (its ``base_pos_m`` and ``base_yaw_deg``)."""
    if robot is None or isinstance(robot, str):
        from asp_gym.sim.robot import get_robot

        robot = get_robot(robot)
    return BasePose(float(robot.base_pos_m[0]), float(robot.base_pos_m[1]), math.radians(float(robot.base_yaw_deg)))


def part_centres_m(assembly) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` (N,) float64 part centres [m] in the world frame."""
    x = np.array([p.x_mm for p in assembly.parts], dtype=np.float64) / _MM_PER_M
    y = np.array([p.y_mm for p in assembly.parts], dtype=np.float64) / _MM_PER_M
    return x, y


def part_workspace_m(assembly, robot: RobotSpec | str | None = None) -> np.ndarray:
    """(N, 3) float32 ``[radius_m, x_m, y_m]`` of each part centre in the robot base frame."""
    bx, by = base_pose(robot).to_base(*part_centres_m(assembly))
    out = np.stack([np.hypot(bx, by), bx, by], axis=1)
    return out.astype(np.float32).reshape(len(assembly.parts), 3)


def surface_offsets_m(assembly) -> np.ndarray:
    """(M,) float64 coordinate [m] of each face plane along its normal's world axis (x for +-x faces)."""
    return np.array([s.offset_mm for s in assembly.surfaces], dtype=np.float64) / _MM_PER_M


def surface_workspace_m(assembly, robot: RobotSpec | str | None = None) -> np.ndarray:
    """(M, 4) float32 ``[nx, ny, x_m, y_m]`` per surface: outward normal and face centre, robot base frame."""
    pose = base_pose(robot)
    out = np.zeros((len(assembly.surfaces), 4), dtype=np.float32)
    for k, surf in enumerate(assembly.surfaces):
        p = assembly.parts[surf.part]
        fp = p.footprint_mm
        nx, ny = _NORMALS[surf.normal]
        cx = (fp[1] if nx > 0 else fp[0]) if nx else p.x_mm
        cy = (fp[3] if ny > 0 else fp[2]) if ny else p.y_mm
        bx, by = pose.to_base(cx / _MM_PER_M, cy / _MM_PER_M)
        bnx, bny = pose.rotate_to_base(nx, ny)
        out[k] = (float(bnx), float(bny), float(bx), float(by))
    return out


def surface_contact_m(assembly) -> np.ndarray:
    """(M, M, 4) float32 ``[facing, overlap_m, lo_m, hi_m]`` of every surface pair.

    For parallel faces i, j of different parts: ``overlap_m`` is the length [m] of the common part of their
    spans along the face direction, ``lo_m``/``hi_m`` its ends [m] relative to the centre of face i,
    measured along face i's tangent (its outward normal turned by +90 degrees, so the values do not change
    when the assembly is rotated); ``facing`` (0 or 1) is 1 when the normals are opposite and each face
    lies in front of the other (e.g. two touching faces). All zero for orthogonal faces, faces of the same
    part and disjoint spans. The relation value alone cannot tell touching faces from coplanar faces side
    by side, nor where a neighbour meets a face (which decides whether it is in the way of the fingers).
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
            out[i, j, 1:] = ((hi - lo) / _MM_PER_M, a / _MM_PER_M, b / _MM_PER_M)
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
    the functions of this module; its fields are in the parts' millimetres, like an assembly's)."""

    parts: tuple[_FootprintPart, ...]
    surfaces: tuple[_FootprintSurface, ...]


def geometry_from_part_workspace(part_workspace_m: np.ndarray, part_type: np.ndarray, surface_type: np.ndarray,
                                 surface_part: np.ndarray, relation: np.ndarray,
                                 robot: RobotSpec | str | None = None) -> FootprintGeometry:
    """Footprints and faces (world frame) from an observation's ``part_workspace`` [m] and graph arrays.

    The positions are turned back from the robot base frame into the world with ``robot``'s base pose,
    so the result holds for any robot; they are rounded to 1 um, below which float32 metres are noise
    (whole-mm layouts come back exactly). Surfaces are numbered clockwise from each part's top face (world
    +y), so a profile's faces are +y, +x, -y, -x and its first face's type says whether it lies along x;
    a bracket's two lateral faces are +-y or +-x, told apart by their relation to a profile's +y face
    (orthogonal: +-x).
    """
    from asp_gym.parts import PART_DIMS, PartType

    pose = base_pose(robot)
    ws = np.asarray(part_workspace_m, dtype=np.float64)
    first: dict[int, int] = {}
    for k, p in enumerate(surface_part):
        first.setdefault(int(p), k)
    top_faces = [first[i] for i in range(len(part_type))
                 if int(part_type[i]) != int(PartType.ANGLE_BRACKET) and i in first]
    parts, surfaces = [], []
    for i, t in enumerate(part_type):
        d = PART_DIMS[PartType(int(t))]
        wx, wy = pose.to_world(ws[i, 1], ws[i, 2])
        x, y = round(float(wx) * _MM_PER_M, 3), round(float(wy) * _MM_PER_M, 3)  # float32 noise off (1 um grid)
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
