"""The part catalog: the thesis's three atomic part types and their surfaces.

Dimensions (all parts share the 20 mm section of the standard 20 mm slot-profile series, e.g. the
"item Profile 5 20x20" / "Bosch Rexroth 20 mm" family):

=================  ==========  =========  ==========  =================================================
part type          length_mm   width_mm   height_mm   surfaces (thesis Sec. 4.2 / 5.1)
=================  ==========  =========  ==========  =================================================
short profile      60          20         20          2 long (type 1), 2 short (type 0)
long profile       180         20         20          2 long (type 3), 2 short (type 2)
angle bracket      20          20         20          2 lateral (type 4); the diagonal face is omitted
=================  ==========  =========  ==========  =================================================

A profile's long axis is its local x axis. The angle bracket is a cast 20 mm corner bracket lying on one
leg: in plan view its footprint is a 20 x 20 mm square; its two *lateral* faces (the triangular cheeks)
are the local +y / -y faces, parallel to each other. Its standing leg is at local -x. Only the lateral
faces are surface nodes, as in the thesis.

Part types and surface types use the thesis's integer codes (Sec. 4.2):
part-type 0 short profile, 1 long profile, 2 angle bracket; surface-type 0 short-profile-short,
1 short-profile-long, 2 long-profile-short, 3 long-profile-long, 4 angle-bracket-lateral.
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
]

PROFILE_SECTION_MM = 20.0
"""Width and height of the square profile section [mm]."""


class PartType(enum.IntEnum):
    """Atomic part types, with the thesis's part-type codes."""

    SHORT_PROFILE = 0
    LONG_PROFILE = 1
    ANGLE_BRACKET = 2


class SurfaceType(enum.IntEnum):
    """Surface types, with the thesis's surface-type codes."""

    SHORT_PROFILE_SHORT = 0
    SHORT_PROFILE_LONG = 1
    LONG_PROFILE_SHORT = 2
    LONG_PROFILE_LONG = 3
    ANGLE_BRACKET_LATERAL = 4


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
MAX_SURFACES_PER_PART = max(SURFACES_PER_PART.values())


def surface_faces(part_type: PartType) -> tuple[tuple[str, SurfaceType], ...]:
    """The surface-node faces of a part type as (local normal direction, surface type) pairs."""
    return _SURFACE_FACES[part_type]  # IntEnum members hash as their codes, so a code works too
