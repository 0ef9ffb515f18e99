"""The part catalog: the thesis's three atomic part types, the 3D level's two more, and their surfaces.

Dimensions (all parts share the 20 mm section of the standard 20 mm slot-profile series, e.g. the
"item Profile 5 20x20" / "Bosch Rexroth 20 mm" family):

=================  ==========  =========  ==========  =================================================
part type          length_mm   width_mm   height_mm   surfaces (thesis Sec. 4.2 / 5.1)
=================  ==========  =========  ==========  =================================================
short profile      60          20         20          2 long (type 1), 2 short (type 0)
long profile       180         20         20          2 long (type 3), 2 short (type 2)
angle bracket      20          20         20          2 lateral (type 4); the diagonal face is omitted
post (3D level)    100         20         20          six faces: 4 long (type 5), 2 ends (type 6)
medium profile     120         20         20          six faces: 4 long (type 7), 2 ends (type 8)
=================  ==========  =========  ==========  =================================================

The flat level (``AssemblySeq-v0``) uses the first three types only (:data:`FLAT_PART_TYPES`), each with the
surfaces of the table; the 3D level (``AssemblySeq3D-v0``) uses all five, each in any of the 24 axis-aligned
orientations, with all six faces as surface nodes (:func:`frame_surface_type`; profiles' top and bottom faces
are long faces too, the bracket's leg and open faces get types 9 and 10). A post is a profile the 3D generator
stands on its end.

A profile's long axis is its local x axis. The angle bracket is a cast 20 mm corner bracket lying on one
leg: in plan view its footprint is a 20 x 20 mm square; its two *lateral* faces (the triangular cheeks)
are the local +y / -y faces, parallel to each other. Its standing leg is at local -x. Only the lateral
faces are surface nodes, as in the thesis.

Part types and surface types use the thesis's integer codes (Sec. 4.2):
part-type 0 short profile, 1 long profile, 2 angle bracket; surface-type 0 short-profile-short,
1 short-profile-long, 2 long-profile-short, 3 long-profile-long, 4 angle-bracket-lateral. The 3D level's codes
continue them (part types 3 post, 4 medium profile; surface types 5-10).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = [
    "PartType",
    "SurfaceType",
    "PartDims",
    "PART_DIMS",
    "SURFACES_PER_PART",
    "MAX_SURFACES_PER_PART",
    "PROFILE_SECTION_MM",
    "FLAT_PART_TYPES",
    "FRAME_PART_TYPES",
    "FRAME_SURFACE_TYPES",
    "frame_surface_type",
]

PROFILE_SECTION_MM = 20.0
"""Width and height of the square profile section [mm]."""


class PartType(enum.IntEnum):
    """Atomic part types, with the thesis's part-type codes."""

    SHORT_PROFILE = 0
    LONG_PROFILE = 1
    ANGLE_BRACKET = 2
    POST = 3
    MEDIUM_PROFILE = 4


FLAT_PART_TYPES: tuple[PartType, ...] = (PartType.SHORT_PROFILE, PartType.LONG_PROFILE, PartType.ANGLE_BRACKET)
"""The part types of the flat level (``AssemblySeq-v0``), the thesis's three."""

FRAME_PART_TYPES: tuple[PartType, ...] = tuple(PartType)
"""The part types of the 3D level (``AssemblySeq3D-v0``): the flat three plus the post and the medium profile."""


class SurfaceType(enum.IntEnum):
    """Surface types, with the thesis's surface-type codes."""

    SHORT_PROFILE_SHORT = 0
    SHORT_PROFILE_LONG = 1
    LONG_PROFILE_SHORT = 2
    LONG_PROFILE_LONG = 3
    ANGLE_BRACKET_LATERAL = 4
    POST_LONG = 5
    POST_END = 6
    MEDIUM_PROFILE_LONG = 7
    MEDIUM_PROFILE_SHORT = 8
    ANGLE_BRACKET_LEG = 9
    ANGLE_BRACKET_OPEN = 10


FRAME_SURFACE_TYPES: dict[PartType, dict[str, SurfaceType]] = {
    PartType.SHORT_PROFILE: {"x": SurfaceType.SHORT_PROFILE_SHORT, "y": SurfaceType.SHORT_PROFILE_LONG,
                             "z": SurfaceType.SHORT_PROFILE_LONG},
    PartType.LONG_PROFILE: {"x": SurfaceType.LONG_PROFILE_SHORT, "y": SurfaceType.LONG_PROFILE_LONG,
                            "z": SurfaceType.LONG_PROFILE_LONG},
    PartType.POST: {"x": SurfaceType.POST_END, "y": SurfaceType.POST_LONG, "z": SurfaceType.POST_LONG},
    PartType.MEDIUM_PROFILE: {"x": SurfaceType.MEDIUM_PROFILE_SHORT, "y": SurfaceType.MEDIUM_PROFILE_LONG,
                              "z": SurfaceType.MEDIUM_PROFILE_LONG},
}
"""Surface type of each local face axis of a profile-like part on the 3D level (``"x"``: the two end faces,
``"y"`` / ``"z"``: the four long faces). The angle bracket's six faces are typed by
:func:`frame_surface_type`: its lateral cheeks (local ±y) as on the flat level, the outer faces of its two legs
(local -x, -z) ``ANGLE_BRACKET_LEG``, the open sides (local +x, +z) ``ANGLE_BRACKET_OPEN``."""


def frame_surface_type(part_type: PartType, local_normal: str) -> SurfaceType:
    """The surface type of the face with local outward normal ``local_normal`` (``"+x"`` ... ``"-z"``) of a part
    on the 3D level, where every part has all six faces as surface nodes (thesis Sec. 7.2, item 1)."""
    if part_type == PartType.ANGLE_BRACKET:
        if local_normal[1] == "y":
            return SurfaceType.ANGLE_BRACKET_LATERAL
        return SurfaceType.ANGLE_BRACKET_LEG if local_normal[0] == "-" else SurfaceType.ANGLE_BRACKET_OPEN
    return FRAME_SURFACE_TYPES[PartType(part_type)][local_normal[1]]


@dataclass(frozen=True)
class PartDims:
    """Box dimensions of a part in its local frame [mm]: x = length, y = width, z = height."""

    length_mm: float
    width_mm: float
    height_mm: float


PART_DIMS: dict[PartType, PartDims] = {
    PartType.SHORT_PROFILE: PartDims(60.0, PROFILE_SECTION_MM, PROFILE_SECTION_MM),
    PartType.LONG_PROFILE: PartDims(180.0, PROFILE_SECTION_MM, PROFILE_SECTION_MM),
    PartType.ANGLE_BRACKET: PartDims(20.0, 20.0, 20.0),
    PartType.POST: PartDims(100.0, PROFILE_SECTION_MM, PROFILE_SECTION_MM),
    PartType.MEDIUM_PROFILE: PartDims(120.0, PROFILE_SECTION_MM, PROFILE_SECTION_MM),
}

# Local outward normals of the faces that are surface nodes, with their surface type.
# Directions: "+x", "-x", "+y", "-y" in the part's local frame.
_SURFACE_FACES: dict[PartType, tuple[tuple[str, SurfaceType], ...]] = {
    PartType.SHORT_PROFILE: (
        ("+y", SurfaceType.SHORT_PROFILE_LONG),
        ("+x", SurfaceType.SHORT_PROFILE_SHORT),
        ("-y", SurfaceType.SHORT_PROFILE_LONG),
        ("-x", SurfaceType.SHORT_PROFILE_SHORT),
    ),
    PartType.LONG_PROFILE: (
        ("+y", SurfaceType.LONG_PROFILE_LONG),
        ("+x", SurfaceType.LONG_PROFILE_SHORT),
        ("-y", SurfaceType.LONG_PROFILE_LONG),
        ("-x", SurfaceType.LONG_PROFILE_SHORT),
    ),
    PartType.ANGLE_BRACKET: (
        ("+y", SurfaceType.ANGLE_BRACKET_LATERAL),
        ("-y", SurfaceType.ANGLE_BRACKET_LATERAL),
    ),
}

SURFACES_PER_PART: dict[PartType, int] = {t: len(f) for t, f in _SURFACE_FACES.items()}
"""Surface nodes per part type on the flat level (on the 3D level every part has six)."""
MAX_SURFACES_PER_PART = max(SURFACES_PER_PART.values())


def surface_faces(part_type: PartType) -> tuple[tuple[str, SurfaceType], ...]:
    """The surface-node faces of a flat-level part type as (local normal direction, surface type) pairs."""
    return _SURFACE_FACES[part_type]  # IntEnum members hash as their codes, so a code works too
