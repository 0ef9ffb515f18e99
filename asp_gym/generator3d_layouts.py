"""Construction geometry of the 3D frames generator: the frame kinds as arithmetic on axis-aligned boxes.

Every construction is built in a local frame (rows of posts along +x from the origin, table top z = 0) on a
10 mm grid, as a list of :class:`Box` values (part type, bounding-box centre, quarter turns, world extents).
No two bounding boxes overlap (interior), so no two collision boxes do either; every part touches the table
or a part it is built on, so the assembly is connected. :mod:`asp_gym.generator3d` turns a layout by a
quarter turn about z, moves it into the robot's reach and builds the :class:`~asp_gym.assembly3d.Assembly3D`.

Kinds (:data:`FRAME_KINDS`):

* ``"portal"``: a row of posts with beams resting on the post tops (each beam end covers half a post top).
* ``"side_beam"``: a row of posts with beams between the post sides at a height, carried only by the two
  angle brackets under each beam end (the bracket's standing leg against the post, its foot under the beam).
* ``"cantilever"``: separate posts each carrying a beam on its top at a random offset (a centred beam is a
  T that stands; an offset beam tips over unless a bracket under it against the post keeps the COM inside).
* ``"span"``: pairs of posts, each carrying a cantilever towards the other; the two beam ends meet and are
  joined by a bracket under or on the joint (the pair stands once joined), or only covered by a short
  profile resting on both (it never stands).
* ``"stack"``: profiles lying on the table with crossed profiles resting on them, layer over layer.

Every kind is then filled up to the wanted size with brackets in corners (post foot and table, post side
and beam bottom, profile and profile) and crossed profiles resting on lying ones.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from asp_gym.parts import PartType

__all__ = ["Box", "FRAME_KINDS", "KIND_MIN_PARTS", "build_layout", "boxes_overlap"]

FRAME_KINDS: tuple[str, ...] = ("portal", "side_beam", "cantilever", "span", "stack")
"""The construction kinds, in the order of ``FrameGenerator.kind_weights``."""

KIND_MIN_PARTS: dict[str, int] = {"portal": 3, "side_beam": 5, "cantilever": 2, "span": 5, "stack": 2}
"""Fewest parts of one bay of each kind (a smaller assembly draws among the kinds that fit)."""

CANTILEVER_OFFSET_P = 0.25
"""Probability that a cantilever's beam sits off centre on its post (else it is a centred T, which stands)."""

CROSSED_OFFSET_P = 0.3
"""Probability that a crossed profile sits off centre on the profile it rests on (else centred)."""

MAX_ROW_MM = 560.0
"""Longest row of bays along x [mm]; more parts go into fillers (this keeps the frame inside the reach band)."""

_LENGTH = {PartType.SHORT_PROFILE: 60.0, PartType.MEDIUM_PROFILE: 120.0, PartType.LONG_PROFILE: 180.0}
_BEAMS = (PartType.MEDIUM_PROFILE, PartType.LONG_PROFILE)
_ALL_BEAMS = (PartType.SHORT_PROFILE, PartType.MEDIUM_PROFILE, PartType.LONG_PROFILE)
_POST_H = 100.0
_SIDE_RZ = {"-x": 0, "-y": 1, "+x": 2, "+y": 3}  # bracket quarter turn about z putting its standing leg there
_EPS = 1e-6


class Box(NamedTuple):
    """One part of a layout: type, bounding-box centre [mm], quarter turns (rx, ry, rz), world extents [mm]."""

    type: PartType
    x: float
    y: float
    z: float
    rot: tuple[int, int, int]
    ext: tuple[float, float, float]

    @property
    def bounds(self) -> tuple[float, float, float, float, float, float]:
        """(x0, x1, y0, y1, z0, z1) [mm]."""
        hx, hy, hz = (e / 2 for e in self.ext)
        return (self.x - hx, self.x + hx, self.y - hy, self.y + hy, self.z - hz, self.z + hz)


def boxes_overlap(a: Box, b: Box) -> bool:
    """Whether the interiors of two bounding boxes intersect."""
    p, q = a.bounds, b.bounds
    return all(p[2 * k] < q[2 * k + 1] - _EPS and q[2 * k] < p[2 * k + 1] - _EPS for k in range(3))


def _post(x: float, y: float) -> Box:
    return Box(PartType.POST, x, y, _POST_H / 2, (0, 1, 0), (20.0, 20.0, _POST_H))


def _beam(ptype: PartType, x: float, y: float, z0: float, axis: str = "x") -> Box:
    length = _LENGTH[ptype]
    if axis == "x":
        return Box(ptype, x, y, z0 + 10.0, (0, 0, 0), (length, 20.0, 20.0))
    return Box(ptype, x, y, z0 + 10.0, (0, 0, 1), (20.0, length, 20.0))


def _bracket(x: float, y: float, z0: float, side: str, foot_up: bool) -> Box:
    """A bracket whose standing leg is on ``side`` of its box; its foot at the bottom (or top if ``foot_up``)."""
    return Box(PartType.ANGLE_BRACKET, x, y, z0 + 10.0, (2 if foot_up else 0, 0, _SIDE_RZ[side]), (20.0, 20.0, 20.0))


def _pick(rng: np.random.Generator, items: tuple):
    return items[int(rng.integers(len(items)))]


def _offset(rng: np.random.Generator, half: float, p_offset: float) -> float:
    """0 (centred) or, with probability ``p_offset``, a random grid offset keeping 10 mm of the part over
    its support's centre line [mm]."""
    if rng.random() >= p_offset:
        return 0.0
    return 10.0 * float(rng.integers(-int(half // 10) + 1, int(half // 10)))


# ---------------------------------------------------------------------------------------------- the kinds
def _portal(rng: np.random.Generator, budget: int) -> list[Box]:
    boxes, x = [_post(0.0, 0.0)], 0.0
    while len(boxes) + 2 <= budget:
        beam = _pick(rng, _ALL_BEAMS)
        span = _LENGTH[beam]
        if x + span > MAX_ROW_MM:
            break
        boxes += [_beam(beam, x + span / 2, 0.0, _POST_H), _post(x + span, 0.0)]
        x += span
    return boxes


def _side_beam(rng: np.random.Generator, budget: int) -> list[Box]:
    boxes, x = [_post(0.0, 0.0)], 0.0
    while len(boxes) + 4 <= budget:
        beam = _pick(rng, _ALL_BEAMS)
        span = _LENGTH[beam] + 20.0
        if x + span > MAX_ROW_MM:
            break
        z0 = 10.0 * float(rng.integers(4, 9))  # beam bottom 40..80 mm: its top at most the post top
        boxes += [_beam(beam, x + span / 2, 0.0, z0),
                  _bracket(x + 20.0, 0.0, z0 - 20.0, "-x", True),
                  _bracket(x + span - 20.0, 0.0, z0 - 20.0, "+x", True),
                  _post(x + span, 0.0)]
        x += span
    return boxes


def _cantilever(rng: np.random.Generator, budget: int) -> list[Box]:
    boxes: list[Box] = []
    x = 0.0
    while len(boxes) + 2 <= budget:
        beam = _pick(rng, _BEAMS)
        half = _LENGTH[beam] / 2
        off = _offset(rng, half, CANTILEVER_OFFSET_P)  # the beam end stays on the post
        start = x + max(10.0, half - off)  # post and beam clear the previous module
        if boxes and start + half + off + 10.0 > MAX_ROW_MM:
            break
        boxes += [_post(start, 0.0), _beam(beam, start + off, 0.0, _POST_H)]
        if len(boxes) < budget and abs(off) >= 20.0 and rng.random() < 0.6:  # a bracket under the overhang
            sign = 1.0 if off > 0 else -1.0
            boxes.append(_bracket(start + sign * 20.0, 0.0, _POST_H - 20.0, "-x" if sign > 0 else "+x", True))
        x = start + max(half + off, 10.0) + 40.0
    return boxes


def _span(rng: np.random.Generator, budget: int) -> list[Box]:
    boxes: list[Box] = []
    x = 0.0
    while len(boxes) + 5 <= budget:
        la, lb = _LENGTH[_pick(rng, _BEAMS)], _LENGTH[_pick(rng, _BEAMS)]
        gap = la + lb - 20.0  # post centre to post centre: each beam end covers its post top
        if boxes and x + gap > MAX_ROW_MM:
            break
        joint = x - 10.0 + la
        a = _beam(_type_of(la), x - 10.0 + la / 2, 0.0, _POST_H)
        b = _beam(_type_of(lb), joint + lb / 2, 0.0, _POST_H)
        how = float(rng.random())
        if how < 0.45:
            tie = _bracket(joint, 0.0, _POST_H - 20.0, _pick(rng, ("-x", "+x")), True)
        elif how < 0.8:
            tie = _bracket(joint, 0.0, _POST_H + 20.0, _pick(rng, ("-y", "+y")), False)
        else:
            tie = _beam(PartType.SHORT_PROFILE, joint, 0.0, _POST_H + 20.0)
        boxes += [_post(x, 0.0), a, b, _post(x + gap, 0.0), tie]
        x += gap + 60.0
    return boxes


def _type_of(length: float) -> PartType:
    return next(t for t, v in _LENGTH.items() if v == length)


def _stack(rng: np.random.Generator, budget: int) -> list[Box]:
    rows = 2 if budget < 5 else int(rng.integers(2, 4))
    pitch = 10.0 * float(rng.integers(4, 13))
    base = _pick(rng, _BEAMS)
    boxes = [_beam(base, 0.0, i * pitch, 0.0) for i in range(min(rows, budget))]
    for _ in range(40):
        if len(boxes) >= budget or len(boxes) >= rows + 4:
            break
        cand = _crossed(rng, boxes, _pick(rng, tuple(b for b in boxes if b.type != PartType.ANGLE_BRACKET)))
        if cand is not None and _fits(cand, boxes):
            boxes.append(cand)
    return boxes


_BUILDERS = {"portal": _portal, "side_beam": _side_beam, "cantilever": _cantilever, "span": _span,
             "stack": _stack}


# ---------------------------------------------------------------------------------------------- fillers
def _lying(b: Box) -> bool:
    return b.type != PartType.ANGLE_BRACKET and b.ext[2] == 20.0


def _crossed(rng: np.random.Generator, boxes: list[Box], under: Box) -> Box | None:
    """A profile resting across the top of the lying profile ``under``, centred on it or at a random offset."""
    if not _lying(under):
        return None
    ptype = _pick(rng, _ALL_BEAMS)
    half = _LENGTH[ptype] / 2
    along_x = under.ext[0] > under.ext[1]
    x0, x1, y0, y1, _, z1 = under.bounds
    lo, hi = (x0 + 10.0, x1 - 10.0) if along_x else (y0 + 10.0, y1 - 10.0)
    at = lo + 10.0 * float(rng.integers(int(round((hi - lo) / 10.0)) + 1))
    off = _offset(rng, half, CROSSED_OFFSET_P)
    if along_x:
        return _beam(ptype, at, under.y + off, z1, "y")
    return _beam(ptype, under.x + off, at, z1, "x")


def _corner_bracket(rng: np.random.Generator, boxes: list[Box], wall: Box) -> Box | None:
    """A bracket with its standing leg against a vertical face of ``wall``: on the table at a post foot or
    a lying profile, on a lying profile against a crossing one, or under a beam against a post side."""
    side = _pick(rng, ("+x", "-x", "+y", "-y"))
    x0, x1, y0, y1, z0, z1 = wall.bounds
    axis = 0 if side[1] == "x" else 1
    lo, hi = ((y0, y1) if axis == 0 else (x0, x1))
    along = lo + 10.0 + 10.0 * float(rng.integers(int(round((hi - lo - 20.0) / 10.0)) + 1))
    face = (x1 + 10.0 if side == "+x" else x0 - 10.0) if axis == 0 else (y1 + 10.0 if side == "+y" else y0 - 10.0)
    x, y = (face, along) if axis == 0 else (along, face)
    leg = {"+x": "-x", "-x": "+x", "+y": "-y", "-y": "+y"}[side]  # the leg faces back towards the wall
    if wall.type == PartType.POST and rng.random() < 0.4:
        return _bracket(x, y, z1 - 20.0, leg, True)  # under a beam on the post top (kept if one is there)
    return _bracket(x, y, z0, leg, False)  # on whatever the wall stands on (the table or a profile)


def _supported_bracket(cand: Box, boxes: list[Box]) -> bool:
    """Whether a bracket's foot rests on the table or a part top, or (foot up) presses a part bottom."""
    x0, x1, y0, y1, z0, z1 = cand.bounds
    foot_up = cand.rot[0] == 2
    level = z1 if foot_up else z0
    if not foot_up and level == 0.0:
        return True
    for b in boxes:
        bx0, bx1, by0, by1, bz0, bz1 = b.bounds
        face = bz0 if foot_up else bz1
        if abs(face - level) < _EPS and min(x1, bx1) - max(x0, bx0) > _EPS and min(y1, by1) - max(y0, by0) > _EPS:
            return True
    return False


def _fits(cand: Box, boxes: list[Box]) -> bool:
    return cand.bounds[4] >= -_EPS and not any(boxes_overlap(cand, b) for b in boxes)


def _filler(rng: np.random.Generator, boxes: list[Box]) -> Box | None:
    anchor = _pick(rng, tuple(boxes))
    if anchor.type == PartType.ANGLE_BRACKET:
        return None
    if _lying(anchor) and rng.random() < 0.35:
        cand = _crossed(rng, boxes, anchor)
    else:
        cand = _corner_bracket(rng, boxes, anchor)
        if cand is not None and not _supported_bracket(cand, boxes):
            return None
    return cand if cand is not None and _fits(cand, boxes) else None


def build_layout(kind: str, num_parts: int, rng: np.random.Generator, tries_per_part: int = 60) -> list[Box] | None:
    """A layout of ``kind`` with exactly ``num_parts`` parts in the local frame, or None when the fillers
    found no room (the caller draws again).

    :param kind: one of :data:`FRAME_KINDS`.
    :param num_parts: the number of parts (at least ``KIND_MIN_PARTS[kind]``).
    :param rng: the random generator (the only source of randomness).
    :param tries_per_part: filler candidates tried per missing part.
    """
    boxes = _BUILDERS[kind](rng, num_parts)
    misses = 0
    while len(boxes) < num_parts:
        cand = _filler(rng, boxes)
        if cand is None:
            misses += 1
            if misses > tries_per_part * num_parts:
                return None
            continue
        boxes.append(cand)
    return boxes
