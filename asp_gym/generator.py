"""Seeded random generator of realistic flat metal structures.

Structures grow part by part: each new part is put flush against a face of an existing part (giving the
T-joints, L-corners, end-to-end runs and side-by-side bundles of profile frames), on a 10 mm grid, with
no overlap. Angle brackets prefer spots that touch two parts at once (the inner corner of a joint), so
profiles end up joined through brackets as in the thesis's data. The finished layout is turned by a
random multiple of 90 degrees and put on the table in front of the robot at a random distance and
bearing.

Work per part is bounded (a fixed number of candidate placements), so generation cost grows
polynomially with the number of parts, never by whole-assembly rejection. Two modes:

* ``"natural"`` (default): no robot in the loop. The mix of feasible and infeasible assemblies and of
  few/many feasible orders is whatever the geometry gives (small assemblies are mostly feasible,
  large ones mostly not; see ``benchmarks/env_throughput.py`` for measured fractions).
* ``"feasible"``: the growth order is kept a valid placement sequence: each candidate part must be
  placeable (MuJoCo IK + collision check) after all earlier ones. Every generated assembly is then
  feasible by construction, at any size, at the cost of one partial validity check per candidate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from asp_gym.assembly import (
    MAX_ASSEMBLY_PARTS,
    ROBOT_BASES_MM,
    TABLE_BOUNDS_MM,
    Assembly,
    Part,
    keepout_violation,
)
from asp_gym.checks import check_int
from asp_gym.errors import InvalidAssemblyError
from asp_gym.parts import PartType

__all__ = ["AssemblyGenerator", "GRID_MM"]

GRID_MM = 10.0
"""All generated coordinates are multiples of this [mm]."""

_FACES = ((1, 0), (-1, 0), (0, 1), (0, -1))


@dataclass
class AssemblyGenerator:
    """Random assemblies of ``min_parts``..``max_parts`` parts.

    :param min_parts: smallest number of parts (inclusive).
    :param max_parts: largest number of parts (inclusive).
    :param type_weights: relative frequency of (short profile, long profile, angle bracket).
    :param candidates: candidate placements scored per new part.
    :param bracket_corner_bias: probability that a bracket takes the candidate touching the most parts.
    :param radius_mm: (min, max) distance of the layout centre from the world origin [mm].
    :param bearing_deg: (min, max) bearing of the layout centre, 0 = world +x [deg].
    :param mode: ``"natural"`` or ``"feasible"`` (see the module docstring).
    :param robot: robot used by ``mode="feasible"`` (name or RobotSpec; default iiwa7). Parts also keep
        clear of its base when it stands somewhere other than a registered robot's base.
    :raises ValueError: for an argument out of range (the message names it).
    """

    min_parts: int = 3
    max_parts: int = 7
    type_weights: tuple[float, float, float] = (0.35, 0.35, 0.30)
    candidates: int = 12
    bracket_corner_bias: float = 0.8
    radius_mm: tuple[float, float] = (480.0, 620.0)
    bearing_deg: tuple[float, float] = (-50.0, 50.0)
    mode: str = "natural"
    robot: object = None

    def __post_init__(self) -> None:
        _int_in("min_parts", self.min_parts, 1, MAX_ASSEMBLY_PARTS)
        _int_in("max_parts", self.max_parts, 1, MAX_ASSEMBLY_PARTS)
        if self.min_parts > self.max_parts:
            raise ValueError(f"need 1 <= min_parts ({self.min_parts}) <= max_parts ({self.max_parts})")
        if self.mode not in ("natural", "feasible"):
            raise ValueError(f"mode={self.mode!r} must be 'natural' or 'feasible'")
        w = _floats(self.type_weights, 3)
        if w is None or (w < 0).any() or w.sum() <= 0:
            raise ValueError(f"type_weights={self.type_weights!r} must be 3 finite non-negative weights, not all 0")
        _int_in("candidates", self.candidates, 1, 10_000)
        b = self.bracket_corner_bias
        if isinstance(b, bool) or not isinstance(b, (int, float)) or not 0.0 <= b <= 1.0:
            raise ValueError(f"bracket_corner_bias={b!r} must be a probability in [0, 1]")
        r = _floats(self.radius_mm, 2)
        if r is None or not 0.0 <= r[0] <= r[1]:
            raise ValueError(f"radius_mm={self.radius_mm!r} must be (min, max) distances [mm] with 0 <= min <= max")
        t = _floats(self.bearing_deg, 2)
        if t is None or not t[0] <= t[1]:
            raise ValueError(f"bearing_deg={self.bearing_deg!r} must be (min, max) angles [deg] with min <= max")
        self._p = w / w.sum()
        self._bases = _keepout_bases(self.robot)
        self._checker = None

    def sample(self, rng: np.random.Generator) -> Assembly:
        """One assembly with a uniformly drawn number of parts."""
        n = int(rng.integers(self.min_parts, self.max_parts + 1))
        return self.generate(n, rng)

    def generate(self, num_parts: int, rng: np.random.Generator) -> Assembly:
        """One assembly of exactly ``num_parts`` parts (1 .. ``MAX_ASSEMBLY_PARTS``)."""
        _int_in("num_parts", num_parts, 1, MAX_ASSEMBLY_PARTS)
        for _ in range(20):
            if self.mode == "feasible":
                # Grow directly in the table frame so each validity check sees the final poses.
                parts = self._grow(num_parts, rng, start=self._start_pose(rng))
                if parts is not None:
                    return Assembly(tuple(parts))
                continue
            layout = self._grow(num_parts, rng)
            placed = self._place(layout, rng)
            if placed is not None:
                return placed
        raise RuntimeError(f"could not generate a {num_parts}-part assembly in 20 attempts with radius_mm="
                           f"{self.radius_mm} and bearing_deg={self.bearing_deg}; widen them")  # pragma: no cover

    def _start_pose(self, rng: np.random.Generator) -> tuple[float, float]:
        r = rng.uniform(*self.radius_mm)
        th = np.radians(rng.uniform(*self.bearing_deg))
        return _snap(r * np.cos(th)), _snap(r * np.sin(th))

    # ------------------------------------------------------------------ growth
    def _new_type(self, rng: np.random.Generator, first: bool) -> PartType:
        if first:
            return PartType(int(rng.choice(2, p=self._p[:2] / self._p[:2].sum())))
        return PartType(int(rng.choice(3, p=self._p)))

    def _candidate(self, anchor: Part, ptype: PartType, rng: np.random.Generator) -> Part:
        yaw = int(rng.integers(4)) * 90
        probe = Part(ptype, 0.0, 0.0, yaw)
        px0, px1, py0, py1 = probe.footprint_mm
        hx, hy = (px1 - px0) / 2, (py1 - py0) / 2
        ax0, ax1, ay0, ay1 = anchor.footprint_mm
        fx, fy = _FACES[int(rng.integers(4))]
        if fx:  # against the anchor's +x / -x face; slide along y keeping >= 20 mm of shared face
            x = ax1 + hx if fx > 0 else ax0 - hx
            lo, hi = ay0 - hy + 20.0, ay1 + hy - 20.0
            y = lo + GRID_MM * int(rng.integers(int((hi - lo) // GRID_MM) + 1)) if hi >= lo else anchor.y_mm
        else:
            y = ay1 + hy if fy > 0 else ay0 - hy
            lo, hi = ax0 - hx + 20.0, ax1 + hx - 20.0
            x = lo + GRID_MM * int(rng.integers(int((hi - lo) // GRID_MM) + 1)) if hi >= lo else anchor.x_mm
        return Part(ptype, x, y, yaw)

    def _grow(self, n: int, rng: np.random.Generator, start: tuple[float, float] | None = None):
        x0, y0 = start if start is not None else (0.0, 0.0)
        parts = [Part(self._new_type(rng, True), x0, y0, int(rng.integers(2)) * 90)]
        if start is not None and not (_inside(parts, self._bases) and self._placeable_last([], parts[0])):
            return None
        stalls = 0
        while len(parts) < n:
            ptype = self._new_type(rng, False)
            cands = []
            for _ in range(self.candidates):
                anchor = parts[int(rng.integers(len(parts)))]
                c = self._candidate(anchor, ptype, rng)
                if any(c.overlaps(p) for p in parts) or (start is not None and not _inside([c], self._bases)):
                    continue
                if ptype == PartType.ANGLE_BRACKET and not any(_leg_contact(c, p) for p in parts):
                    continue  # a bracket is fastened by a leg, not hung by a lateral cheek
                cands.append(c)
            if ptype == PartType.ANGLE_BRACKET and cands and rng.random() < self.bracket_corner_bias:
                contacts = [sum(c.touches(p) for p in parts) for c in cands]
                best = max(contacts)
                cands = [c for c, k in zip(cands, contacts, strict=True) if k == best]
            if start is not None:  # feasible mode: keep the growth order a valid placement sequence
                order = rng.permutation(len(cands))
                cands = next(([cands[i]] for i in order if self._placeable_last(parts, cands[i])), [])
            if not cands:
                stalls += 1
                if stalls > 30 * n:
                    return None
                continue
            parts.append(cands[int(rng.integers(len(cands)))])
        return parts

    # ------------------------------------------------------------------ table placement
    def _transform(self, layout: list[Part], rng: np.random.Generator) -> list[Part]:
        turns = int(rng.integers(4))
        cx = np.mean([p.x_mm for p in layout])
        cy = np.mean([p.y_mm for p in layout])
        r = rng.uniform(*self.radius_mm)
        th = np.radians(rng.uniform(*self.bearing_deg))
        tx = GRID_MM * round((r * np.cos(th) - cx) / GRID_MM)
        ty = GRID_MM * round((r * np.sin(th) - cy) / GRID_MM)
        out = []
        for p in layout:
            q = p.transformed(turns, False, (cx, cy))
            out.append(Part(q.type, _snap(q.x_mm + tx), _snap(q.y_mm + ty), q.yaw_deg))
        return out

    def _place(self, layout: list[Part], rng: np.random.Generator) -> Assembly | None:
        for _ in range(10):
            parts = self._transform(layout, rng)
            if not _inside(parts, self._bases):
                continue
            try:
                return Assembly(tuple(parts))
            except InvalidAssemblyError:  # pragma: no cover - growth guarantees validity
                continue
        return None

    def _placeable_last(self, parts: list[Part], cand: Part) -> bool:
        """Whether ``cand`` can be placed when all of ``parts`` are already placed (MuJoCo check)."""
        if self._checker is None:
            from asp_gym.sim.checker import PlacementChecker

            self._checker = PlacementChecker(self.robot)
        a = Assembly(tuple(parts) + (cand,))
        target = a.parts.index(cand)
        others = ((1 << a.num_parts) - 1) & ~(1 << target)
        return self._checker.table(a, parts=[target]).is_valid(others, target)


def _leg_contact(bracket: Part, other: Part) -> bool:
    """Whether ``other`` touches one of the bracket's leg faces (its local +x / -x faces)."""
    if not bracket.touches(other):
        return False
    a, b = bracket.footprint_mm, other.footprint_mm
    x_face = abs(a[1] - b[0]) < 1e-6 or abs(b[1] - a[0]) < 1e-6  # contact across a world x face
    legs_along_x = bracket.yaw_deg in (0, 180)
    return x_face == legs_along_x


def _snap(v: float) -> float:
    return float(GRID_MM * round(v / GRID_MM))


def _inside(parts: list[Part], bases: tuple[tuple[float, float], ...]) -> bool:
    """Whether every part is on the table and clear of every robot base in ``bases``."""
    xmin, xmax, ymin, ymax = TABLE_BOUNDS_MM
    for p in parts:
        fp = p.footprint_mm
        if fp[0] < xmin or fp[1] > xmax or fp[2] < ymin or fp[3] > ymax:
            return False
        if keepout_violation(fp, bases) is not None:
            return False
    return True


def _keepout_bases(robot: Any) -> tuple[tuple[float, float], ...]:
    """The registered robots' base positions [mm], plus ``robot``'s if it is a RobotSpec standing elsewhere."""
    bases = list(dict.fromkeys(ROBOT_BASES_MM.values()))
    pos = getattr(robot, "base_pos_m", None)
    if pos is not None:
        own = (round(1000.0 * float(pos[0]), 6), round(1000.0 * float(pos[1]), 6))
        if own not in bases:
            bases.append(own)
    return tuple(bases)


def _int_in(name: str, value: Any, lo: int, hi: int) -> None:
    check_int(f"AssemblyGenerator.{name}" if name != "num_parts" else name, value, lo=lo, hi=hi,
              hint="asp_gym.MAX_ASSEMBLY_PARTS is the largest" if hi == MAX_ASSEMBLY_PARTS else "")


def _floats(value: Any, n: int) -> np.ndarray | None:
    """``value`` as ``n`` finite floats, or None."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return None
    if arr.shape != (n,) or not all(math.isfinite(x) for x in arr):
        return None
    return arr
