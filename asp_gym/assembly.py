"""Assemblies as immutable, validated values (their JSON schema: :mod:`asp_gym.assembly_json`).

An :class:`Assembly` is a set of :class:`Part` s lying flat on the table, axis-aligned (yaw in 90-degree
steps), not overlapping, inside the table, and connected (every part touches another, and the touch
graph is connected). Coordinates are the table (world) frame in millimetres; the default robot's base
stands at the origin.

Numbering follows the thesis (Sec. 4.2): parts are sorted from the one closest to the environment
origin (ties broken by x, then y, then part type); surfaces are numbered part by part, clockwise in plan
view starting from the part's top (the face whose outward normal is world +y), i.e. top, right, bottom,
left. The constructor always puts parts in this canonical order, so ``Assembly.parts[i]`` is part ``i``.

Error messages name parts by their position in the input (the order of the user's file or of the
sequence given to the constructor), not by the canonical number, so that "part 3" is the fourth part the
user wrote.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from asp_gym.errors import InvalidAssemblyError
from asp_gym.parts import FLAT_PART_TYPES, PART_DIMS, PartType, SurfaceType, surface_faces

__all__ = [
    "Part",
    "Assembly",
    "Surface",
    "TABLE_BOUNDS_MM",
    "ROBOT_KEEPOUT_RADIUS_MM",
    "ROBOT_BASES_MM",
    "MAX_ASSEMBLY_PARTS",
    "keepout_violation",
]

MAX_ASSEMBLY_PARTS = 24
"""Hard upper bound on the number of parts (states are bitmasks; the expert is exponential in N)."""

TABLE_BOUNDS_MM = (-400.0, 1200.0, -800.0, 800.0)
"""Table top extent (x_min, x_max, y_min, y_max) [mm] in the world frame; the robot base is at the origin."""

ROBOT_KEEPOUT_RADIUS_MM = 120.0
"""No part footprint may come closer than this to a robot base axis [mm] (the base flange)."""

ROBOT_BASES_MM: dict[str, tuple[float, float]] = {
    "iiwa7": (0.0, 0.0),
    "iiwa7_offset": (-150.0, 300.0),
    "iiwa14": (0.0, 0.0),
}
"""Table positions (x, y) [mm] of the bases of the registered robots (``asp_gym.sim.robot.ROBOTS``; a test
checks that the two agree). The keep-out zone is around every one of them, so one assembly is valid on
the table whichever registered robot stands at it."""

_MAX_YAW_DEG = 360

_EPS_MM = 1e-6
_PART_TYPE_NAMES = {t.name.lower(): t for t in FLAT_PART_TYPES}
_DIRS = {"+x": (1, 0), "-x": (-1, 0), "+y": (0, 1), "-y": (0, -1)}
_CLOCKWISE = ("+y", "+x", "-y", "-x")  # top, right, bottom, left in plan view


def _rotate_dir(local: str, yaw_deg: int) -> str:
    """The world direction of the local face direction ``local`` of a part at ``yaw_deg`` (0/90/180/270)."""
    dx, dy = _DIRS[local]
    c, s = round(math.cos(math.radians(yaw_deg))), round(math.sin(math.radians(yaw_deg)))
    world = (c * dx - s * dy, s * dx + c * dy)
    return next(k for k, v in _DIRS.items() if v == world)


_PART_TYPES = tuple(PartType)  # indexed by code: faster than calling the enum on the parsing hot path


_FOOTPRINT_INDEX = {"+x": 1, "-x": 0, "+y": 3, "-y": 2}  # the face plane's entry of Part.footprint_mm


@functools.cache
def _faces_in_world(ptype: PartType, yaw_deg: int) -> tuple[tuple[SurfaceType, str, int], ...]:
    """``(surface type, world normal, footprint index of its plane)`` of a part's surface faces, clockwise
    from the top in plan view (the surface numbering of the module docstring); cached, as there are only
    twelve (type, yaw) pairs."""
    faces = [(stype, _rotate_dir(local, yaw_deg)) for local, stype in surface_faces(ptype)]
    faces.sort(key=lambda f: _CLOCKWISE.index(f[1]))
    return tuple((stype, normal, _FOOTPRINT_INDEX[normal]) for stype, normal in faces)


@dataclass(frozen=True)
class Part:
    """One part lying flat on the table.

    :param type: the part type (a :class:`~asp_gym.parts.PartType` or its integer code).
    :param x_mm: x of the footprint centre in the world frame [mm].
    :param y_mm: y of the footprint centre in the world frame [mm].
    :param yaw_deg: rotation about the vertical axis [deg], one of 0, 90, 180, 270 (other multiples of 90
        in [-360, 360] are normalised into this range).
    :raises InvalidAssemblyError: for a type that is not a :class:`PartType` or its integer code (a bool or
        float is refused), a coordinate that is not a finite number, or another yaw.
    """

    type: PartType
    x_mm: float
    y_mm: float
    yaw_deg: int = 0

    def __post_init__(self) -> None:
        _check_part_fields(self.type, self.x_mm, self.y_mm, self.yaw_deg)
        object.__setattr__(self, "type", _PART_TYPES[int(self.type)])
        object.__setattr__(self, "x_mm", float(self.x_mm))
        object.__setattr__(self, "y_mm", float(self.y_mm))
        object.__setattr__(self, "yaw_deg", int(self.yaw_deg) % 360)
        d = PART_DIMS[self.type]
        ex, ey = (d.length_mm, d.width_mm) if self.yaw_deg in (0, 180) else (d.width_mm, d.length_mm)
        x, y = self.x_mm, self.y_mm
        object.__setattr__(self, "_footprint", (x - ex / 2, x + ex / 2, y - ey / 2, y + ey / 2))

    @property
    def footprint_mm(self) -> tuple[float, float, float, float]:
        """Axis-aligned footprint (x_min, x_max, y_min, y_max) [mm]."""
        return self._footprint

    def touches(self, other: Part) -> bool:
        """True when the two footprints share a boundary segment of positive length (face contact)."""
        a, b = self.footprint_mm, other.footprint_mm
        ox = min(a[1], b[1]) - max(a[0], b[0])
        oy = min(a[3], b[3]) - max(a[2], b[2])
        return (abs(ox) <= _EPS_MM and oy > _EPS_MM) or (abs(oy) <= _EPS_MM and ox > _EPS_MM)

    def overlaps(self, other: Part) -> bool:
        """True when the two footprints' interiors intersect."""
        a, b = self.footprint_mm, other.footprint_mm
        ox = min(a[1], b[1]) - max(a[0], b[0])
        oy = min(a[3], b[3]) - max(a[2], b[2])
        return ox > _EPS_MM and oy > _EPS_MM

    def transformed(self, quarter_turns: int = 0, mirror: bool = False, about_mm=(0.0, 0.0)) -> Part:
        """This part after mirroring (y -> -y about ``about_mm``) and then rotating by 90-degree steps."""
        x, y = self.x_mm - about_mm[0], self.y_mm - about_mm[1]
        yaw = self.yaw_deg
        if mirror:
            y, yaw = -y, -yaw
        for _ in range(quarter_turns % 4):
            x, y, yaw = -y, x, yaw + 90
        return Part(self.type, x + about_mm[0], y + about_mm[1], yaw % 360)


@dataclass(frozen=True)
class Surface:
    """A surface node: a vertical face of a part, in world coordinates.

    :param part: index of the owning part.
    :param type: surface type (thesis code).
    :param normal: outward normal in plan view, one of ``"+x", "-x", "+y", "-y"``.
    :param offset_mm: the face plane's coordinate along its normal axis [mm] (x for ±x faces, y for ±y).
    """

    part: int
    type: SurfaceType
    normal: str
    offset_mm: float


def _number(where: str, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidAssemblyError(f"{where}: field {name!r}: {_short(value)} is not a number")
    try:
        v = float(value)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v):
        raise InvalidAssemblyError(f"{where}: field {name!r}: {_short(value)} is not finite")
    return v


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _check_part_fields(ptype: Any, x: Any, y: Any, yaw: Any) -> None:
    where = "part"  # Assembly.from_dict adds the part's index
    if isinstance(ptype, (bool, np.bool_)) or not isinstance(ptype, (int, np.integer)) or not 0 <= int(ptype) <= 2:
        raise InvalidAssemblyError(
            f"{where}: field 'type': unknown part type {_short(ptype)} (expected one of "
            f"{sorted(_PART_TYPE_NAMES)} or the integer codes 0-2)"
        )
    _number(where, "x_mm", x)
    _number(where, "y_mm", y)
    v = _number(where, "yaw_deg", yaw)
    if v % 90 != 0 or abs(v) > _MAX_YAW_DEG:
        raise InvalidAssemblyError(f"{where}: field 'yaw_deg': {_short(yaw)} is not a multiple of 90 in "
                                   f"[-{_MAX_YAW_DEG}, {_MAX_YAW_DEG}]")


def _canonical_key(p: Part) -> tuple:
    return (round(math.hypot(p.x_mm, p.y_mm), 6), p.x_mm, p.y_mm, int(p.type), p.yaw_deg)


@dataclass(frozen=True)
class Assembly:
    """An immutable, validated assembly: parts on the table, in the thesis's canonical numbering.

    :param parts: the parts (any order; they are renumbered canonically, see the module docstring).
    :raises InvalidAssemblyError: when the assembly is empty, has more than ``MAX_ASSEMBLY_PARTS`` parts,
        or a part is malformed, overlaps another, leaves the table, enters the robot base keep-out, or is
        not connected to the rest. The message names the offending part and field.
    """

    parts: tuple[Part, ...] = field()
    level = "flat"
    """The level this assembly belongs to (``AssemblySeq-v0``; the 3D level's :class:`asp_gym.assembly3d.Assembly3D`
    says ``"frames3d"``)."""

    def __post_init__(self) -> None:
        parts = self.parts
        if not isinstance(parts, Iterable):
            raise InvalidAssemblyError("assembly: field 'parts': must be a sequence of Part")
        parts = tuple(parts)
        if len(parts) == 0:
            raise InvalidAssemblyError("assembly: field 'parts': an assembly needs at least one part")
        if len(parts) > MAX_ASSEMBLY_PARTS:
            raise InvalidAssemblyError(
                f"assembly: field 'parts': {len(parts)} parts is more than the maximum {MAX_ASSEMBLY_PARTS}"
            )
        for i, p in enumerate(parts):
            if not isinstance(p, Part):
                raise InvalidAssemblyError(f"part {i}: expected a Part, got {type(p).__name__}")
        _validate_layout(parts)  # in the given order, so messages name the parts as the user numbered them
        object.__setattr__(self, "parts", tuple(sorted(parts, key=_canonical_key)))

    # ----------------------------------------------------------------- derived geometry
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
    def surfaces(self) -> tuple[Surface, ...]:
        """All surface nodes, numbered part by part, clockwise from each part's top."""
        out: list[Surface] = []
        for i, p in enumerate(self.parts):
            fp = p.footprint_mm
            out.extend(Surface(i, stype, normal, fp[k]) for stype, normal, k in _faces_in_world(p.type, p.yaw_deg))
        return tuple(out)

    @cached_property
    def touching(self) -> np.ndarray:
        """Symmetric boolean contact matrix between parts, shape (N, N)."""
        n = self.num_parts
        m = np.zeros((n, n), dtype=bool)
        for i in range(n):
            for j in range(i + 1, n):
                m[i, j] = m[j, i] = self.parts[i].touches(self.parts[j])
        return m

    def transformed(self, quarter_turns: int = 0, mirror: bool = False, about_mm=None) -> Assembly:
        """The assembly mirrored (optional) and rotated by 90-degree steps about ``about_mm``
        (default: the grid-snapped centroid of the part centres)."""
        if about_mm is None:
            cx = float(np.mean([p.x_mm for p in self.parts]))
            cy = float(np.mean([p.y_mm for p in self.parts]))
            about_mm = (round(cx / 10) * 10, round(cy / 10) * 10)
        return Assembly(tuple(p.transformed(quarter_turns, mirror, about_mm) for p in self.parts))

    # ----------------------------------------------------------------- JSON (asp_gym/assembly_json.py)
    def to_dict(self) -> dict[str, Any]:
        """The JSON object (schema ``asp_gym.assembly``, :func:`asp_gym.assembly_json.assembly_to_dict`)."""
        from asp_gym.assembly_json import assembly_to_dict

        return assembly_to_dict(self)

    def to_json(self, indent: int | None = None) -> str:
        """Serialise as JSON text (schema ``asp_gym.assembly``, :func:`asp_gym.assembly_json.assembly_to_json`)."""
        from asp_gym.assembly_json import assembly_to_json

        return assembly_to_json(self, indent)

    @classmethod
    def from_dict(cls, data: Any) -> Assembly:
        """Build an assembly from :meth:`to_dict` data (:func:`asp_gym.assembly_json.assembly_from_dict`).

        :raises InvalidAssemblyError: on a missing, unknown or wrongly typed field, an unsupported schema
            version, more than ``MAX_ASSEMBLY_PARTS`` parts, or an impossible layout.
        """
        from asp_gym.assembly_json import assembly_from_dict

        return assembly_from_dict(data)

    @classmethod
    def from_json(cls, text: str | bytes) -> Assembly:
        """Parse JSON text written by :meth:`to_json` (:func:`asp_gym.assembly_json.assembly_from_json`).

        :raises InvalidAssemblyError: on text that is too long, malformed JSON, or any invalid field.
        """
        from asp_gym.assembly_json import assembly_from_json

        return assembly_from_json(text)

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> Assembly:
        """Read an assembly JSON file (:func:`asp_gym.assembly_json.assembly_from_file`).

        :raises InvalidAssemblyError: when the file cannot be read or is not a valid assembly; the message
            starts with the file name.
        """
        from asp_gym.assembly_json import assembly_from_file

        return assembly_from_file(path)


def keepout_violation(footprint_mm: tuple[float, float, float, float],
                      bases_mm: Iterable[tuple[float, float]] | None = None) -> tuple[float, float] | None:
    """The first robot base (x, y) [mm] whose keep-out circle (``ROBOT_KEEPOUT_RADIUS_MM``) the footprint
    ``(x_min, x_max, y_min, y_max)`` [mm] enters, or None.

    :param bases_mm: the base positions (default: every registered robot's, ``ROBOT_BASES_MM``).
    """
    x0, x1, y0, y1 = footprint_mm
    for bx, by in (ROBOT_BASES_MM.values() if bases_mm is None else bases_mm):
        # distance from the base axis to the footprint rectangle
        dx = max(x0 - bx, 0.0, bx - x1)
        dy = max(y0 - by, 0.0, by - y1)
        if math.hypot(dx, dy) < ROBOT_KEEPOUT_RADIUS_MM - _EPS_MM:
            return (float(bx), float(by))
    return None


def _robots_at(base: tuple[float, float]) -> str:
    names = [n for n, b in ROBOT_BASES_MM.items() if b == base]
    return f" ({', '.join(names)})" if names else ""


def _validate_layout(parts: Sequence[Part]) -> None:
    xmin, xmax, ymin, ymax = TABLE_BOUNDS_MM
    for i, p in enumerate(parts):
        fp = p.footprint_mm
        if fp[0] < xmin - _EPS_MM or fp[1] > xmax + _EPS_MM:
            raise InvalidAssemblyError(f"part {i}: field 'x_mm': footprint {fp[:2]} leaves the table {xmin, xmax}")
        if fp[2] < ymin - _EPS_MM or fp[3] > ymax + _EPS_MM:
            raise InvalidAssemblyError(f"part {i}: field 'y_mm': footprint {fp[2:]} leaves the table {ymin, ymax}")
        base = keepout_violation(fp)
        if base is not None:
            raise InvalidAssemblyError(
                f"part {i}: field 'x_mm'/'y_mm': footprint comes within {ROBOT_KEEPOUT_RADIUS_MM:.0f} mm "
                f"of the robot base at ({base[0]:.0f}, {base[1]:.0f}) mm{_robots_at(base)}"
            )
    for i in range(len(parts)):
        for j in range(i):
            if parts[i].overlaps(parts[j]):
                raise InvalidAssemblyError(f"part {i}: field 'x_mm'/'y_mm': overlaps part {j}")
    if len(parts) > 1:
        seen = {0}
        frontier = [0]
        while frontier:
            k = frontier.pop()
            for j in range(len(parts)):
                if j not in seen and parts[k].touches(parts[j]):
                    seen.add(j)
                    frontier.append(j)
        missing = [i for i in range(len(parts)) if i not in seen]
        if missing:
            i = missing[0]
            isolated = not any(parts[i].touches(parts[j]) for j in range(len(parts)) if j != i)
            why = "touches no other part" if isolated else "is not connected to part 0 through touching parts"
            raise InvalidAssemblyError(f"part {i}: field 'x_mm'/'y_mm': {why}")
