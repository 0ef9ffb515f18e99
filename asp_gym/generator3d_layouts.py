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

Every kind is then filled up to the wanted size (:data:`FILLER_KINDS`, drawn by weight) with crossed profiles
resting on lying ones and brackets in corners (post foot and table, profile and profile, post side and beam
bottom).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from asp_gym.parts import PartType

__all__ = ["Box", "FRAME_KINDS", "FILLER_KINDS", "DEFAULT_FILLER_WEIGHTS", "KIND_MIN_PARTS", "build_layout",
           "boxes_overlap"]

FRAME_KINDS: tuple[str, ...] = ("portal", "side_beam", "cantilever", "span", "stack")
"""The construction kinds, in the order of ``FrameGenerator.kind_weights``."""

FILLER_KINDS: tuple[str, ...] = ("crossed", "corner_bracket", "beam_bracket")
"""The fillers, in the order of ``FrameGenerator.filler_weights``: a profile resting across a lying one; a
bracket with its foot down and its leg against a post or profile (post foot and table, profile and table,
profile and crossing profile); a bracket with its foot up under a beam and its leg against the post side."""

DEFAULT_FILLER_WEIGHTS: tuple[float, float, float] = (0.3, 0.45, 0.25)
"""Default relative frequency of the :data:`FILLER_KINDS`."""

KIND_MIN_PARTS: dict[str, int] = {"portal": 3, "side_beam": 5, "cantilever": 2, "span": 5, "stack": 2}
"""Fewest parts of one bay of each kind (a smaller assembly draws among the kinds that fit)."""

CANTILEVER_OFFSET_P = 0.25
"""Probability that a cantilever's beam sits off centre on its post (else it is a centred T, which stands)."""

CROSSED_OFFSET_P = 0.15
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
        cand = _crossed(rng, _pick(rng, tuple(b for b in boxes if b.type != PartType.ANGLE_BRACKET)))
        if cand is not None and _fits(cand, boxes):
            boxes.append(cand)
    return boxes


_BUILDERS = {"portal": _portal, "side_beam": _side_beam, "cantilever": _cantilever, "span": _span,
             "stack": _stack}


# ---------------------------------------------------------------------------------------------- fillers
def _lying(b: Box) -> bool:
    return b.type != PartType.ANGLE_BRACKET and b.ext[2] == 20.0


def _crossed(rng: np.random.Generator, under: Box) -> Box | None:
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


def _corner_bracket(rng: np.random.Generator, wall: Box, foot_up: bool) -> Box:
    """A bracket with its standing leg against a vertical face of ``wall``, on whatever the wall stands on (the
    table at a post foot or a lying profile, or a profile under a crossing one) or, ``foot_up``, under the
    beam on a post's top (the caller checks that a part is there)."""
    side = _pick(rng, ("+x", "-x", "+y", "-y"))
    x0, x1, y0, y1, z0, z1 = wall.bounds
    axis = 0 if side[1] == "x" else 1
    lo, hi = ((y0, y1) if axis == 0 else (x0, x1))
    along = lo + 10.0 + 10.0 * float(rng.integers(int(round((hi - lo - 20.0) / 10.0)) + 1))
    face = (x1 + 10.0 if side == "+x" else x0 - 10.0) if axis == 0 else (y1 + 10.0 if side == "+y" else y0 - 10.0)
    x, y = (face, along) if axis == 0 else (along, face)
    leg = {"+x": "-x", "-x": "+x", "+y": "-y", "-y": "+y"}[side]  # the leg faces back towards the wall
    return _bracket(x, y, z1 - 20.0, leg, True) if foot_up else _bracket(x, y, z0, leg, False)


def _supported_bracket(cand: Box, boxes: list[Box]) -> bool:
    """Whether a bracket's foot rests on the table or a part top, or (foot up) presses a part bottom."""
    foot_up = cand.rot[0] == 2
    level = cand.bounds[5] if foot_up else cand.bounds[4]
    if not foot_up and level == 0.0:
        return True
    return any(abs((b.bounds[4] if foot_up else b.bounds[5]) - level) < _EPS and _overlap_xy(cand, b) for b in boxes)


def _carries(post: Box, boxes: list[Box]) -> bool:
    """Whether some part rests on the top of ``post`` (so a bracket fits under it against the post side)."""
    top = post.bounds[5]
    return any(abs(b.bounds[4] - top) < _EPS and _overlap_xy(post, b) for b in boxes)


def _overlap_xy(a: Box, b: Box) -> bool:
    p, q = a.bounds, b.bounds
    return min(p[1], q[1]) - max(p[0], q[0]) > _EPS and min(p[3], q[3]) - max(p[2], q[2]) > _EPS


def _fits(cand: Box, boxes: list[Box]) -> bool:
    return cand.bounds[4] >= -_EPS and not any(boxes_overlap(cand, b) for b in boxes)


def _filler(rng: np.random.Generator, boxes: list[Box], weights: np.ndarray) -> Box | None:
    """One filler candidate of a kind drawn by ``weights`` among the kinds that have an anchor part, or None
    when it does not fit."""
    anchors = (tuple(b for b in boxes if _lying(b)),
               tuple(b for b in boxes if b.type != PartType.ANGLE_BRACKET),
               tuple(b for b in boxes if b.type == PartType.POST and _carries(b, boxes)))
    w = np.array([wk if pool else 0.0 for wk, pool in zip(weights, anchors, strict=True)])
    if w.sum() <= 0:
        return None
    kind = int(rng.choice(len(FILLER_KINDS), p=w / w.sum()))
    anchor = _pick(rng, anchors[kind])
    if kind == 0:
        cand = _crossed(rng, anchor)
    else:
        cand = _corner_bracket(rng, anchor, foot_up=kind == 2)
        if not _supported_bracket(cand, boxes):
            return None
    return cand if cand is not None and _fits(cand, boxes) else None


def build_layout(kind: str, num_parts: int, rng: np.random.Generator,
                 filler_weights: tuple[float, float, float] = DEFAULT_FILLER_WEIGHTS,
                 tries_per_part: int = 60) -> list[Box] | None:
    """A layout of ``kind`` with exactly ``num_parts`` parts in the local frame, or None when the fillers
    found no room (the caller draws again).

    :param kind: one of :data:`FRAME_KINDS`.
    :param num_parts: the number of parts (at least ``KIND_MIN_PARTS[kind]``).
    :param rng: the random generator (the only source of randomness).
    :param filler_weights: relative frequency of the :data:`FILLER_KINDS` (non-negative, not all 0).
    :param tries_per_part: filler candidates tried per missing part.
    """
    weights = np.asarray(filler_weights, dtype=float)
    boxes = _BUILDERS[kind](rng, num_parts)
    misses = 0
    while len(boxes) < num_parts:
        cand = _filler(rng, boxes, weights)
        if cand is None:
            misses += 1
            if misses > tries_per_part * num_parts:
                return None
            continue
        boxes.append(cand)
    return boxes
