"""Assemblies of the 3D level (``frames3d``): parts in any axis-aligned orientation, stacked under gravity.

A :class:`Part3D` is a part type (:mod:`asp_gym.parts`: the flat level's three plus the post and the medium
profile) at a position and one of the 24 axis-aligned orientations (:mod:`asp_gym.orientation`). Its
position ``(x_mm, y_mm, z_mm)`` is the centre of its bounding box in the world frame [mm]: the table top is
z = 0 and the default robot's base stands at the origin, as on the flat level. Every orientation keeps the
part's faces axis-aligned, so its bounding box and its collision boxes are world axis-aligned boxes: one for
a profile or a post, two for the angle bracket, which collides as its L (a 3 mm foot and a 3 mm standing leg)
and not as its 20 mm bounding cube.

An :class:`Assembly3D` is validated: 1 to ``MAX_ASSEMBLY_PARTS`` parts, inside the table in plan, not below the
table top nor above :data:`MAX_HEIGHT_MM`, out of every registered robot's base keep-out (the footprint of the
bounding box), no two parts' collision boxes overlapping, and every part connected to the table through parts
that touch (share a face patch of positive area). Parts are numbered canonically: by the plan distance of
their centre from the origin, then z, x, y, type and orientation, so ``Assembly3D.parts[i]`` is part ``i``.
Error messages name parts by their position in the input, like :mod:`asp_gym.assembly`.

Surfaces (thesis Sec. 7.2, item 1): every part has all six faces of its bounding box as surface nodes,
numbered part by part in the order +z, +y, +x, -y, -x, -z (world normals); their types are
:func:`asp_gym.parts.frame_surface_type` of the local face.

Masses, for the stability rule (:mod:`asp_gym.stability`): profiles and posts 0.35 kg per metre of length (a
20 x 20 light slot profile; the item / Bosch Rexroth 20 mm catalogues list 0.3-0.4 kg/m), uniform, so the
centre of mass is the box centre; the angle bracket 0.02 kg at the centroid of its L.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from asp_gym.assembly import (
    MAX_ASSEMBLY_PARTS,
    TABLE_BOUNDS_MM,
    Assembly,
    Part,
    _number,
    _robots_at,
    _short,
    keepout_violation,
)
from asp_gym.errors import InvalidAssemblyError
from asp_gym.orientation import Orientation
from asp_gym.parts import FRAME_PART_TYPES, PART_DIMS, PartType, SurfaceType, frame_surface_type

__all__ = [
    "Part3D",
    "Assembly3D",
    "Surface3D",
    "Box",
    "MAX_HEIGHT_MM",
    "PROFILE_KG_PER_M",
    "BRACKET_KG",
    "BRACKET_LEG_MM",
    "FRAME_PART_TYPE_NAMES",
]

MAX_HEIGHT_MM = 400.0
"""Highest point a part may reach above the table top [mm]."""

PROFILE_KG_PER_M = 0.35
"""Mass of a 20 x 20 profile or post per metre of length [kg/m]."""

BRACKET_KG = 0.02
"""Mass of a 20 mm angle bracket [kg]."""

BRACKET_LEG_MM = 3.0
"""Thickness of each leg of the angle bracket's L [mm]."""

Box = tuple[float, float, float, float, float, float]
"""A world axis-aligned box ``(x0, x1, y0, y1, z0, z1)`` [mm]."""

FRAME_PART_TYPE_NAMES = {t.name.lower(): t for t in FRAME_PART_TYPES}
"""JSON names of the 3D level's part types (``"post"``, ``"medium_profile"``, ...)."""

_EPS_MM = 1e-6
_NORMALS = ("+z", "+y", "+x", "-y", "-x", "-z")  # the surface numbering order within a part
_AXIS = {"x": 0, "y": 1, "z": 2}


def _local_boxes(ptype: PartType) -> tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...]:
    """``(centre, half sizes)`` of a part's collision boxes in its local frame, relative to its box centre [mm]."""
    d = PART_DIMS[ptype]
    if ptype != PartType.ANGLE_BRACKET:
        return (((0.0, 0.0, 0.0), (d.length_mm / 2, d.width_mm / 2, d.height_mm / 2)),)
    hx, hy, hz, t = d.length_mm / 2, d.width_mm / 2, d.height_mm / 2, BRACKET_LEG_MM
    foot = ((0.0, 0.0, -hz + t / 2), (hx, hy, t / 2))  # the leg lying at local -z, full 20 x 20
    leg = ((-hx + t / 2, 0.0, t / 2), (t / 2, hy, hz - t / 2))  # the standing leg at local -x, above the foot
    return foot, leg


@functools.cache
def _local_com(ptype: PartType) -> tuple[float, float, float]:
    boxes = _local_boxes(ptype)
    vol = [8 * h[0] * h[1] * h[2] for _, h in boxes]
    return tuple(sum(v * c[k] for v, (c, _) in zip(vol, boxes, strict=True)) / sum(vol) for k in range(3))


def _check_part3d_fields(ptype: Any, x: Any, y: Any, z: Any, rot: Any) -> None:
    where = "part"  # Assembly3D.from_dict and the constructor add the part's index
    codes = [int(t) for t in FRAME_PART_TYPES]
    if isinstance(ptype, (bool, np.bool_)) or not isinstance(ptype, (int, np.integer)) or int(ptype) not in codes:
        raise InvalidAssemblyError(f"{where}: field 'type': unknown part type {_short(ptype)} (expected one of "
                                   f"{sorted(FRAME_PART_TYPE_NAMES)} or the integer codes 0-{max(codes)})")
    for name, value in (("x_mm", x), ("y_mm", y), ("z_mm", z)):
        _number(where, name, value)
    if (not isinstance(rot, (tuple, list)) or len(rot) != 3
            or any(isinstance(r, (bool, np.bool_)) or not isinstance(r, (int, np.integer)) or not -3 <= r <= 3
                   for r in rot)):
        raise InvalidAssemblyError(f"{where}: field 'rot': {_short(rot)} is not three quarter-turn counts "
                                   "(integers in -3..3) about x, y and z")


@dataclass(frozen=True)
class Part3D:
    """One part of a 3D assembly.

    :param type: the part type (a :class:`~asp_gym.parts.PartType` or its integer code, 0-4).
    :param x_mm, y_mm, z_mm: centre of the part's bounding box in the world frame [mm].
    :param rot: quarter turns ``(rx, ry, rz)`` about world x, then y, then z (:mod:`asp_gym.orientation`);
        normalised to the canonical triple of the rotation.
    :raises InvalidAssemblyError: for an unknown type, a coordinate that is not a finite number, or a ``rot``
        that is not three integers in -3..3.
    """

    type: PartType
    x_mm: float
    y_mm: float
    z_mm: float
    rot: tuple[int, int, int] = (0, 0, 0)

    def __post_init__(self) -> None:
        _check_part3d_fields(self.type, self.x_mm, self.y_mm, self.z_mm, self.rot)
        object.__setattr__(self, "type", PartType(int(self.type)))
        for name in ("x_mm", "y_mm", "z_mm"):
            object.__setattr__(self, name, float(getattr(self, name)))
        orientation = Orientation.from_quarter_turns(*(int(r) for r in self.rot))
        object.__setattr__(self, "rot", orientation.quarter_turns)
        centre = (self.x_mm, self.y_mm, self.z_mm)
        boxes = []
        for c, h in _local_boxes(self.type):
            wc = orientation.apply(c)
            wh = [abs(v) for v in orientation.apply(h)]
            boxes.append(tuple(v for k in range(3) for v in (centre[k] + wc[k] - wh[k], centre[k] + wc[k] + wh[k])))
        object.__setattr__(self, "_boxes", tuple(boxes))
        object.__setattr__(self, "_box", tuple(
            f(b[2 * k + s] for b in boxes) for k in range(3) for s, f in ((0, min), (1, max))))

    @property
    def orientation(self) -> Orientation:
        return Orientation.from_quarter_turns(*self.rot)

    @property
    def box_mm(self) -> Box:
        """The bounding box ``(x0, x1, y0, y1, z0, z1)`` [mm]."""
        return self._box

    @property
    def extents_mm(self) -> tuple[float, float, float]:
        b = self._box
        return (b[1] - b[0], b[3] - b[2], b[5] - b[4])

    @property
    def footprint_mm(self) -> tuple[float, float, float, float]:
        """The plan footprint of the bounding box ``(x0, x1, y0, y1)`` [mm]."""
        return self._box[:4]

    @property
    def collision_boxes_mm(self) -> tuple[Box, ...]:
        """The world axis-aligned boxes the part collides as (the bracket: its foot, then its leg) [mm]."""
        return self._boxes

    @property
    def mass_kg(self) -> float:
        if self.type == PartType.ANGLE_BRACKET:
            return BRACKET_KG
        return PROFILE_KG_PER_M * PART_DIMS[self.type].length_mm / 1000.0

    @property
    def com_mm(self) -> np.ndarray:
        """Centre of mass in the world frame (3,) [mm]."""
        c = self.orientation.apply(_local_com(self.type))
        return np.array([self.x_mm + c[0], self.y_mm + c[1], self.z_mm + c[2]])

    @classmethod
    def from_flat(cls, part: Part) -> Part3D:
        """The flat level's ``part`` lying on the table (its yaw as a rotation about z)."""
        return cls(part.type, part.x_mm, part.y_mm, PART_DIMS[part.type].height_mm / 2, (0, 0, part.yaw_deg // 90))


@dataclass(frozen=True)
class Surface3D:
    """A surface node: one face of a part's bounding box, in world coordinates.

    :param part: index of the owning part.
    :param type: surface type (:func:`asp_gym.parts.frame_surface_type`).
    :param normal: outward world normal, one of ``"+x", "-x", "+y", "-y", "+z", "-z"``.
    :param offset_mm: the face plane's coordinate along its normal axis [mm].
    :param rect_mm: the face's extent ``(lo, hi, lo, hi)`` along the two other axes, in x, y, z order [mm].
    """

    part: int
    type: SurfaceType
    normal: str
    offset_mm: float
    rect_mm: tuple[float, float, float, float]


def _overlaps(a: Box, b: Box) -> tuple[float, float, float]:
    return tuple(min(a[2 * k + 1], b[2 * k + 1]) - max(a[2 * k], b[2 * k]) for k in range(3))


def _boxes_touch(a: Box, b: Box) -> bool:
    o = _overlaps(a, b)
    flush = [abs(v) <= _EPS_MM for v in o]
    return sum(flush) == 1 and all(v > _EPS_MM for v, f in zip(o, flush, strict=True) if not f)


def _boxes_overlap(a: Box, b: Box) -> bool:
    return all(v > _EPS_MM for v in _overlaps(a, b))


def _parts_touch(p: Part3D, q: Part3D) -> bool:
    return any(_boxes_touch(a, b) for a in p.collision_boxes_mm for b in q.collision_boxes_mm)


def _on_table(p: Part3D) -> bool:
    return any(abs(b[4]) <= _EPS_MM for b in p.collision_boxes_mm)


def _canonical_key(p: Part3D) -> tuple:
    return (round(math.hypot(p.x_mm, p.y_mm), 6), p.z_mm, p.x_mm, p.y_mm, int(p.type), p.rot)


@dataclass(frozen=True)
class Assembly3D:
    """An immutable, validated 3D assembly in canonical numbering (see the module docstring).

    :param parts: the :class:`Part3D` s, in any order.
    :raises InvalidAssemblyError: naming the offending part (its position in the input) and field.
    """

    parts: tuple[Part3D, ...] = field()
    level = "frames3d"

    def __post_init__(self) -> None:
        parts = self.parts
        if not isinstance(parts, Iterable):
            raise InvalidAssemblyError("assembly: field 'parts': must be a sequence of Part3D")
        parts = tuple(parts)
        if not parts:
            raise InvalidAssemblyError("assembly: field 'parts': an assembly needs at least one part")
        if len(parts) > MAX_ASSEMBLY_PARTS:
            raise InvalidAssemblyError(
                f"assembly: field 'parts': {len(parts)} parts is more than the maximum {MAX_ASSEMBLY_PARTS}")
        for i, p in enumerate(parts):
            if not isinstance(p, Part3D):
                raise InvalidAssemblyError(f"part {i}: expected a Part3D, got {type(p).__name__}")
        _validate_layout3d(parts)
        object.__setattr__(self, "parts", tuple(sorted(parts, key=_canonical_key)))

    @property
    def num_parts(self) -> int:
        return len(self.parts)

    def __len__(self) -> int:
        return len(self.parts)

    @cached_property
    def part_types(self) -> np.ndarray:
        """Part-type codes, shape (N,), int64."""
        return np.array([int(p.type) for p in self.parts], dtype=np.int64)

    @cached_property
    def touching(self) -> np.ndarray:
        """Symmetric boolean face-contact matrix between parts, shape (N, N)."""
        n = self.num_parts
        m = np.zeros((n, n), dtype=bool)
        for i in range(n):
            for j in range(i + 1, n):
                m[i, j] = m[j, i] = _parts_touch(self.parts[i], self.parts[j])
        return m

    @cached_property
    def on_table(self) -> np.ndarray:
        """Whether each part rests a face on the table top, shape (N,)."""
        return np.array([_on_table(p) for p in self.parts], dtype=bool)

    def contact_patches(self, i: int) -> dict[int, list[tuple[float, float, float, float]]]:
        """The support patches of part ``i``: ``{supporter: [(x0, x1, y0, y1), ...]}`` [mm], where a supporter
        is a part whose collision-box top touches a collision-box bottom of part ``i`` with positive area, or
        ``-1`` for the table."""
        out: dict[int, list[tuple[float, float, float, float]]] = {}
        for b in self.parts[i].collision_boxes_mm:
            if abs(b[4]) <= _EPS_MM:
                out.setdefault(-1, []).append(b[:4])
            for j, q in enumerate(self.parts):
                if j == i:
                    continue
                for c in q.collision_boxes_mm:
                    if abs(c[5] - b[4]) <= _EPS_MM:
                        x0, x1 = max(b[0], c[0]), min(b[1], c[1])
                        y0, y1 = max(b[2], c[2]), min(b[3], c[3])
                        if x1 - x0 > _EPS_MM and y1 - y0 > _EPS_MM:
                            out.setdefault(j, []).append((x0, x1, y0, y1))
        return out

    @cached_property
    def surfaces(self) -> tuple[Surface3D, ...]:
        """Six surface nodes per part, numbered part by part in the order +z, +y, +x, -y, -x, -z."""
        out: list[Surface3D] = []
        for i, p in enumerate(self.parts):
            b, r = p.box_mm, np.array(p.orientation.rows)
            for normal in _NORMALS:
                k = _AXIS[normal[1]]
                sign = 1 if normal[0] == "+" else -1
                local = r.T[:, k] * sign  # the local direction that points along this world normal: R^T n
                axis = int(np.flatnonzero(local)[0])
                local_name = ("+" if local[axis] > 0 else "-") + "xyz"[axis]
                others = [m for m in range(3) if m != k]
                rect = (b[2 * others[0]], b[2 * others[0] + 1], b[2 * others[1]], b[2 * others[1] + 1])
                out.append(Surface3D(i, frame_surface_type(p.type, local_name), normal,
                                     b[2 * k + (1 if sign > 0 else 0)], rect))
        return tuple(out)

    @classmethod
    def from_flat(cls, assembly: Assembly) -> Assembly3D:
        """The flat ``assembly`` as a 3D one (every part on the table, its yaw a rotation about z)."""
        return cls(tuple(Part3D.from_flat(p) for p in assembly.parts))

    # ----------------------------------------------------------------- JSON (asp_gym/assembly_json.py)
    def to_dict(self) -> dict[str, Any]:
        """The JSON object (schema ``asp_gym.assembly`` version 2, :func:`asp_gym.assembly_json.assembly_to_dict`)."""
        from asp_gym.assembly_json import assembly_to_dict

        return assembly_to_dict(self)

    def to_json(self, indent: int | None = None) -> str:
        from asp_gym.assembly_json import assembly_to_json

        return assembly_to_json(self, indent)

    @classmethod
    def from_dict(cls, data: Any) -> Assembly3D:
        """Read :meth:`to_dict` data; refuses data of another level (see :func:`asp_gym.assembly_json.assembly_from_dict`)."""
        return _expect_3d(_from("assembly_from_dict", data))

    @classmethod
    def from_json(cls, text: str | bytes) -> Assembly3D:
        return _expect_3d(_from("assembly_from_json", text))

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> Assembly3D:
        return _expect_3d(_from("assembly_from_file", path), os.fspath(path))


def _from(reader: str, arg: Any):
    import asp_gym.assembly_json as aj

    return getattr(aj, reader)(arg)


def _expect_3d(assembly, where: str = "assembly") -> Assembly3D:
    if not isinstance(assembly, Assembly3D):
        raise InvalidAssemblyError(f"{where}: a flat assembly (schema version 1), not a 3D one; read it with "
                                   "asp_gym.Assembly.from_file, or convert it with Assembly3D.from_flat")
    return assembly


def _validate_layout3d(parts: tuple[Part3D, ...]) -> None:
    xmin, xmax, ymin, ymax = TABLE_BOUNDS_MM
    for i, p in enumerate(parts):
        x0, x1, y0, y1, z0, z1 = p.box_mm
        if x0 < xmin - _EPS_MM or x1 > xmax + _EPS_MM:
            raise InvalidAssemblyError(f"part {i}: field 'x_mm': box {(x0, x1)} leaves the table {xmin, xmax}")
        if y0 < ymin - _EPS_MM or y1 > ymax + _EPS_MM:
            raise InvalidAssemblyError(f"part {i}: field 'y_mm': box {(y0, y1)} leaves the table {ymin, ymax}")
        if z0 < -_EPS_MM:
            raise InvalidAssemblyError(f"part {i}: field 'z_mm': bottom at {z0:g} mm is below the table top (z = 0)")
        if z1 > MAX_HEIGHT_MM + _EPS_MM:
            raise InvalidAssemblyError(f"part {i}: field 'z_mm': top at {z1:g} mm is above the "
                                       f"{MAX_HEIGHT_MM:.0f} mm limit")
        base = keepout_violation(p.footprint_mm)
        if base is not None:
            raise InvalidAssemblyError(
                f"part {i}: field 'x_mm'/'y_mm': footprint comes within the keep-out of the robot base at "
                f"({base[0]:.0f}, {base[1]:.0f}) mm{_robots_at(base)}")
    for i in range(len(parts)):
        for j in range(i):
            if any(_boxes_overlap(a, b) for a in parts[i].collision_boxes_mm for b in parts[j].collision_boxes_mm):
                raise InvalidAssemblyError(f"part {i}: field 'x_mm'/'y_mm'/'z_mm': overlaps part {j}")
    seen = {i for i, p in enumerate(parts) if _on_table(p)}
    frontier = list(seen)
    while frontier:
        k = frontier.pop()
        for j in range(len(parts)):
            if j not in seen and _parts_touch(parts[k], parts[j]):
                seen.add(j)
                frontier.append(j)
    missing = [i for i in range(len(parts)) if i not in seen]
    if missing:
        i = missing[0]
        isolated = not any(_parts_touch(parts[i], parts[j]) for j in range(len(parts)) if j != i)
        why = "touches neither the table nor another part" if isolated else \
            "is not connected to the table through touching parts"
        raise InvalidAssemblyError(f"part {i}: field 'x_mm'/'y_mm'/'z_mm': {why}")
