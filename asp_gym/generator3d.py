"""Seeded random generator of 3D aluminium frames (the ``frames3d`` level, issue 20).

A sample is built in three steps:

1. draw the number of parts (uniform in ``min_parts..max_parts``) and a construction kind (by
   ``kind_weights`` among the kinds that fit that many parts; see :mod:`asp_gym.generator3d_layouts`:
   posts with beams on their tops, beams between post sides on brackets, cantilevers, spans of two
   cantilevers joined at the tips, stacked and crossed profiles);
2. build the kind's bays in a local frame and fill up to the wanted size with crossed profiles and
   brackets in corners (``filler_weights``; a bounded number of tries per part, and a layout that finds
   no room is drawn again, at most ``attempts`` times);
3. turn the layout by a random quarter turn about z and move it in front of the robot (base at the
   origin), so that every part centre lies ``reach_mm`` from the base in the xy plane (a standing post's
   within ``post_reach_mm``), clear of the robot keep-out; then build the
   :class:`~asp_gym.assembly3d.Assembly3D` (which validates it).

No robot is in the loop: feasibility is whatever the geometry gives. The kinds differ on purpose: portals
and bracketed side beams stand, an offset cantilever tips over unless a bracket under it keeps its centre
of mass over the post, spans need a holder until they are joined (and a profile laid over the joint never
joins them), and crowded corners box brackets in. Change the mix with ``kind_weights`` and
``filler_weights``.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from asp_gym.assembly import MAX_ASSEMBLY_PARTS, ROBOT_BASES_MM, TABLE_BOUNDS_MM, keepout_violation
from asp_gym.assembly3d import Assembly3D, Part3D
from asp_gym.checks import check_float, check_int
from asp_gym.generator3d_layouts import (
    DEFAULT_FILLER_WEIGHTS,
    FILLER_KINDS,
    FRAME_KINDS,
    KIND_MIN_PARTS,
    Box,
    build_layout,
)
from asp_gym.parts import PartType

__all__ = ["FrameGenerator", "FRAME_KINDS", "FILLER_KINDS", "kind_summary"]

_GRID_MM = 10.0
_TOP_MM = 400.0


@dataclass(frozen=True)
class FrameGenerator:
    """Random 3D frames of ``min_parts``..``max_parts`` parts.

    :param min_parts: smallest number of parts (inclusive, at least 2).
    :param max_parts: largest number of parts (inclusive).
    :param kind_weights: relative frequency of each kind of :data:`FRAME_KINDS` (``portal``, ``side_beam``,
        ``cantilever``, ``span``, ``stack``); a size too small for a kind draws among the others.
    :param filler_weights: relative frequency of each filler of :data:`FILLER_KINDS` (``crossed`` profiles,
        ``corner_bracket`` with its foot down, ``beam_bracket`` under a beam against a post side) that fills a
        kind's bays up to the drawn size; a filler with no part to lean on in a layout is not drawn there.
    :param reach_mm: (min, max) xy distance of every part centre from the robot base at the origin [mm].
    :param post_reach_mm: largest xy distance of a standing post's centre from the base [mm] (the gripper
        takes a post at its top, 100 mm up, which the arm reaches less far: helper 2's MuJoCo checker of
        session 9 found 13 of 33 posts between 750 and 800 mm unreachable and none of 356 closer ones).
    :param bearing_deg: (min, max) bearing of the frame centre, 0 = world +x [deg].
    :param attempts: layouts tried per sample before giving up (a RuntimeError names the fields to widen).
    :raises ValueError: for a field out of range (the message names it).
    """

    min_parts: int = 3
    max_parts: int = 15
    kind_weights: tuple[float, ...] = (0.2, 0.2, 0.2, 0.2, 0.2)
    filler_weights: tuple[float, ...] = DEFAULT_FILLER_WEIGHTS
    reach_mm: tuple[float, float] = (400.0, 800.0)
    post_reach_mm: float = 750.0
    bearing_deg: tuple[float, float] = (-60.0, 60.0)
    attempts: int = 50

    def __post_init__(self) -> None:
        hint = "asp_gym.MAX_ASSEMBLY_PARTS is the largest"
        check_int("FrameGenerator.min_parts", self.min_parts, lo=2, hi=MAX_ASSEMBLY_PARTS, hint=hint)
        check_int("FrameGenerator.max_parts", self.max_parts, lo=2, hi=MAX_ASSEMBLY_PARTS, hint=hint)
        if self.min_parts > self.max_parts:
            raise ValueError(f"FrameGenerator: need min_parts ({self.min_parts}) <= max_parts ({self.max_parts})")
        w = _floats(self.kind_weights, len(FRAME_KINDS))
        if w is None or (w < 0).any() or w.sum() <= 0:
            raise ValueError(f"FrameGenerator.kind_weights={self.kind_weights!r}: must be {len(FRAME_KINDS)} finite "
                             f"non-negative weights for {FRAME_KINDS}, not all 0")
        f = _floats(self.filler_weights, len(FILLER_KINDS))
        if f is None or (f < 0).any() or f.sum() <= 0:
            raise ValueError(f"FrameGenerator.filler_weights={self.filler_weights!r}: must be {len(FILLER_KINDS)} "
                             f"finite non-negative weights for {FILLER_KINDS}, not all 0")
        fits = [k for k, wk in zip(FRAME_KINDS, w, strict=True) if wk > 0 and KIND_MIN_PARTS[k] <= self.max_parts]
        if not fits:
            raise ValueError(f"FrameGenerator.kind_weights={self.kind_weights!r}: no weighted kind fits "
                             f"max_parts={self.max_parts} (fewest parts per kind: {KIND_MIN_PARTS})")
        r = _floats(self.reach_mm, 2)
        if r is None or not 0.0 <= r[0] < r[1]:
            raise ValueError(f"FrameGenerator.reach_mm={self.reach_mm!r}: must be (min, max) [mm] with 0 <= min < max")
        check_float("FrameGenerator.post_reach_mm", self.post_reach_mm, lo=float(r[0]),
                    hint="a post's centre must fit in reach_mm too")
        t = _floats(self.bearing_deg, 2)
        if t is None or not t[0] <= t[1]:
            raise ValueError(f"FrameGenerator.bearing_deg={self.bearing_deg!r}: must be (min, max) [deg], min <= max")
        check_int("FrameGenerator.attempts", self.attempts, lo=1, hi=100_000)

    def sample(self, rng: np.random.Generator) -> Assembly3D:
        """One frame with a uniformly drawn number of parts."""
        return self.sample_with_kind(rng)[0]

    def sample_with_kind(self, rng: np.random.Generator) -> tuple[Assembly3D, str]:
        """One frame with a uniformly drawn number of parts (among the sizes some weighted kind fits), and the
        name of its construction kind."""
        sizes = [n for n in range(self.min_parts, self.max_parts + 1) if self._kind_weights(n).any()]
        return self.generate_with_kind(sizes[int(rng.integers(len(sizes)))], rng)

    def generate(self, num_parts: int, rng: np.random.Generator, kind: str | None = None) -> Assembly3D:
        """One frame of exactly ``num_parts`` parts (2 .. ``MAX_ASSEMBLY_PARTS``), of ``kind`` (one of
        :data:`FRAME_KINDS`, drawn by ``kind_weights`` among those that fit when None)."""
        return self.generate_with_kind(num_parts, rng, kind)[0]

    def generate_with_kind(self, num_parts: int, rng: np.random.Generator,
                           kind: str | None = None) -> tuple[Assembly3D, str]:
        """As :meth:`generate`, with the name of the frame's construction kind."""
        check_int("num_parts", num_parts, lo=2, hi=MAX_ASSEMBLY_PARTS)
        if kind is None:
            p = self._kind_weights(num_parts)
            if not p.any():
                raise ValueError(f"num_parts={num_parts}: no weighted kind fits (fewest parts: {KIND_MIN_PARTS})")
            kind = FRAME_KINDS[int(rng.choice(len(FRAME_KINDS), p=p / p.sum()))]
        elif kind not in FRAME_KINDS or KIND_MIN_PARTS[kind] > num_parts:
            raise ValueError(f"kind={kind!r}: must be one of {FRAME_KINDS} with at least KIND_MIN_PARTS parts")
        for _ in range(self.attempts):
            layout = build_layout(kind, num_parts, rng, tuple(float(v) for v in self.filler_weights))
            parts = None if layout is None else self._place(layout, rng)
            if parts is not None:
                return Assembly3D(parts), kind
        raise RuntimeError(f"could not generate a {num_parts}-part {kind!r} frame in {self.attempts} attempts with "
                           f"reach_mm={self.reach_mm}, bearing_deg={self.bearing_deg} and filler_weights="
                           f"{self.filler_weights}; widen the ranges or give more fillers weight")

    def _kind_weights(self, n: int) -> np.ndarray:
        w = np.asarray(self.kind_weights, dtype=float)
        return np.array([wk if KIND_MIN_PARTS[k] <= n else 0.0 for k, wk in zip(FRAME_KINDS, w, strict=True)])

    def _place(self, layout: list[Box], rng: np.random.Generator) -> tuple[Part3D, ...] | None:
        """The layout turned and moved into the reach band as parts, or None after 20 tries."""
        lo, hi = self.reach_mm
        for _ in range(20):
            turns = int(rng.integers(4))
            boxes = [_turned(b, turns) for b in layout]
            cx = (min(b.bounds[0] for b in boxes) + max(b.bounds[1] for b in boxes)) / 2
            cy = (min(b.bounds[2] for b in boxes) + max(b.bounds[3] for b in boxes)) / 2
            r = rng.uniform(lo, hi)
            th = math.radians(rng.uniform(*self.bearing_deg))
            tx = _snap(r * math.cos(th) - cx)
            ty = _snap(r * math.sin(th) - cy)
            moved = [b._replace(x=b.x + tx, y=b.y + ty) for b in boxes]
            if all(_in_reach(b, lo, min(hi, self.post_reach_mm) if b.type == PartType.POST else hi) for b in moved):
                return tuple(Part3D(b.type, b.x, b.y, b.z, b.rot) for b in moved)
        return None


def _turned(b: Box, turns: int) -> Box:
    """``b`` turned by ``turns`` quarter turns about the world z axis through the origin."""
    x, y, ext = b.x, b.y, b.ext
    for _ in range(turns):
        x, y, ext = -y, x, (ext[1], ext[0], ext[2])
    return Box(b.type, x + 0.0, y + 0.0, b.z, (b.rot[0], b.rot[1], (b.rot[2] + turns) % 4), ext)


def _in_reach(b: Box, lo: float, hi: float) -> bool:
    x0, x1, y0, y1, z0, z1 = b.bounds
    xmin, xmax, ymin, ymax = TABLE_BOUNDS_MM
    if not (lo <= math.hypot(b.x, b.y) <= hi and z0 >= 0.0 and z1 <= _TOP_MM):
        return False
    if x0 < xmin or x1 > xmax or y0 < ymin or y1 > ymax:
        return False
    return keepout_violation((x0, x1, y0, y1), tuple(dict.fromkeys(ROBOT_BASES_MM.values()))) is None


def kind_summary(samples: Iterable[tuple[Assembly3D, str]]) -> str:
    """A text table of generated frames per kind: count, share, mean and range of part counts, part types.

    :param samples: ``(assembly, kind)`` pairs, as ``FrameGenerator.sample_with_kind`` returns them.
    """
    rows: dict[str, list[Assembly3D]] = {}
    for a, kind in samples:
        rows.setdefault(kind, []).append(a)
    total = sum(len(v) for v in rows.values())
    lines = [f"{'kind':<11} {'count':>5} {'share':>6} {'parts':>6} {'range':>7}  part types"]
    for kind in [k for k in FRAME_KINDS if k in rows] + sorted(set(rows) - set(FRAME_KINDS)):
        group = rows[kind]
        sizes = [a.num_parts for a in group]
        types = Counter(int(t) for a in group for t in a.part_types)
        mix = " ".join(f"{_type_name(t)}={c}" for t, c in sorted(types.items()))
        lines.append(f"{kind:<11} {len(group):>5} {len(group) / total:>6.1%} {np.mean(sizes):>6.2f} "
                     f"{min(sizes):>3}-{max(sizes):<3}  {mix}")
    lines.append(f"{'total':<11} {total:>5}")
    return "\n".join(lines)


def _type_name(code: int) -> str:
    return PartType(code).name.lower()


def _snap(v: float) -> float:
    return float(_GRID_MM * round(v / _GRID_MM))


def _floats(value: Any, n: int) -> np.ndarray | None:
    """``value`` as ``n`` finite floats, or None."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return None
    if arr.shape != (n,) or not all(math.isfinite(x) for x in arr):
        return None
    return arr
