"""The set-dependent physics of the ``frames3d`` level: which placed parts stand and which must be held.

The facts are computed once per assembly (:func:`stability_facts`); the rule reads a state (bitmask ``S``
of placed parts) and is pure, analytic and memoised, so it costs microseconds per state:

* **Rigid bodies.** An angle bracket bolts every part it touches: the clusters of ``S`` are the connected
  components of the ``joins`` graph restricted to ``S`` (bit ``j`` of ``joins[i]`` is set when ``i`` or
  ``j`` is a bracket and they touch). Parts that only rest on each other are separate bodies.
* **Stable.** A cluster ``C`` is stable when the xy centre of mass of its members *and of the loads resting
  on it* lies inside the convex hull of the support patches of its members on the table or on placed parts
  outside ``C``, at least ``eps_mm`` (default 0.5 mm) inside every edge of the hull. A cluster with no such
  support is not stable.
* **Loads.** Clusters are judged top down (each before the clusters it rests on). A stable cluster passes its
  weight, with the loads it carries, to what it rests on: all of it at its centre of mass when it rests on one
  placed cluster alone; shared among several supports in inverse proportion to the distance from that centre
  of mass to each support's patch centroid (the lever rule of two supports on a line), at those centroids (the
  table's share leaves the system). A held cluster is fixed by its holder and passes nothing down. Without
  loads (``pass_loads=False``) each cluster is judged by its own weight; the MuJoCo settle test
  (``benchmarks/stability_settle.py``) agrees with the rule with loads on more states: a part resting on the
  overhanging end of a beam tips the beam.
* **Held.** Every placed cluster that is not stable is held. A held cluster is fixed by its holder, so it
  is a valid support for the others (the rule never recurses). The holder grips the heaviest member of the
  cluster that does not rest on the table (the heaviest member if all do; ties: the lowest index):
  :meth:`StabilityFacts.holder_parts`.
* :meth:`StabilityFacts.held_parts` is the bitmask of the parts in held clusters and
  :meth:`StabilityFacts.num_held` their number; :class:`asp_gym.core3d.FramesValidityTable` bounds the
  latter by the hold budget and asks for zero once every part is placed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["StabilityFacts", "HoldState", "stability_facts", "point_in_hull"]

_ARRAY_FIELDS = ("mass", "com", "is_bracket", "joins", "patches")


@dataclass(frozen=True)
class HoldState:
    """What the rule says about one state.

    :param held_parts: bitmask of the parts in held clusters.
    :param holder_parts: bitmask of the parts the holders grip (one per held cluster).
    :param num_held: number of held clusters.
    :param held_clusters: the held clusters, each a bitmask, in the order of their lowest member.
    """

    held_parts: int
    holder_parts: int
    num_held: int
    held_clusters: tuple[int, ...]


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _hull(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Convex hull, counter-clockwise, without collinear points (Andrew's monotone chain)."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts
    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and _cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and _cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def point_in_hull(x: float, y: float, points: list[tuple[float, float]], eps_mm: float) -> bool:
    """Whether ``(x, y)`` lies inside the convex hull of ``points``, at least ``eps_mm`` from every edge.

    A hull without area (fewer than three points not on one line) contains no point.
    """
    if not points or x < min(p[0] for p in points) + eps_mm or x > max(p[0] for p in points) - eps_mm \
            or y < min(p[1] for p in points) + eps_mm or y > max(p[1] for p in points) - eps_mm:
        return False  # outside the bounding box shrunk by the margin: outside the hull
    hull = _hull(points)
    if len(hull) < 3:
        return False
    for i, a in enumerate(hull):
        b = hull[(i + 1) % len(hull)]
        ex, ey = b[0] - a[0], b[1] - a[1]
        # Signed distance of the point to the edge's line, positive on the inner (left) side.
        if (ex * (y - a[1]) - ey * (x - a[0])) < eps_mm * (ex * ex + ey * ey) ** 0.5:
            return False
    return True


def _inside(x: float, y: float, corners: list[tuple[float, float]], eps_mm: float) -> bool:
    """:func:`point_in_hull` over rectangle corners (four per rectangle), with a shortcut: a point inside
    one rectangle, ``eps_mm`` from its sides, is inside the hull."""
    for r in range(0, len(corners), 4):
        (x0, y0), (x1, y1) = corners[r], corners[r + 2]
        if x0 + eps_mm <= x <= x1 - eps_mm and y0 + eps_mm <= y <= y1 - eps_mm:
            return True
    return point_in_hull(x, y, corners, eps_mm)


@dataclass(frozen=True, eq=False)
class StabilityFacts:
    """Per-assembly facts the stability rule reads (see the module docstring for the rule).

    :param mass: float array (N,): mass of each part [kg].
    :param com: float array (N, 3): centre of mass of each part in the world [mm].
    :param is_bracket: bool array (N,): the part is an angle bracket.
    :param joins: int64 array (N,): bit ``j`` of ``joins[i]`` set when ``i`` or ``j`` is a bracket and they
        touch (symmetric).
    :param patches: float array (N, N + 1, R, 4): the support rectangles ``(x0, x1, y0, y1)`` [mm] of part
        ``i`` on supporter ``j`` (``j = N`` is the table), padded with NaN.
    :param eps_mm: how far inside the support hull the centre of mass must lie [mm].
    :param pass_loads: stable clusters pass their weight down to what they rest on (the module docstring);
        False judges every cluster by its own weight.
    """

    mass: np.ndarray
    com: np.ndarray
    is_bracket: np.ndarray
    joins: np.ndarray
    patches: np.ndarray
    eps_mm: float = 0.5
    pass_loads: bool = True

    def __post_init__(self) -> None:
        n = int(self.mass.shape[0])
        shapes = {"mass": (n,), "com": (n, 3), "is_bracket": (n,), "joins": (n,)}
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"StabilityFacts.{name} has shape {getattr(self, name).shape}, expected {shape}")
        if self.patches.ndim != 4 or self.patches.shape[:2] != (n, n + 1) or self.patches.shape[3] != 4:
            raise ValueError(f"StabilityFacts.patches has shape {self.patches.shape}, expected ({n}, {n + 1}, R, 4)")
        for name in _ARRAY_FIELDS:
            getattr(self, name).setflags(write=False)
        corners: list[dict[int, list[tuple[float, float]]]] = []
        for i in range(n):
            per: dict[int, list[tuple[float, float]]] = {}
            for j in range(n + 1):
                for x0, x1, y0, y1 in self.patches[i, j].tolist():
                    if not np.isnan(x0):
                        per.setdefault(j, []).extend([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
            corners.append(per)
        sup = tuple(sum(1 << j for j in per if j < n) for per in corners)
        mass = self.mass.tolist()
        com = self.com.tolist()
        object.__setattr__(self, "_n", n)
        object.__setattr__(self, "_corners", tuple(corners))
        object.__setattr__(self, "_sup", sup)
        object.__setattr__(self, "_mass", tuple(mass))
        # the holder's preference: parts off the table first (a clamp grips what would fall), then the heaviest
        object.__setattr__(self, "_grip_key", tuple((n not in per, m) for per, m in zip(corners, mass, strict=True)))
        object.__setattr__(self, "_mxy", tuple((m * c[0], m * c[1]) for m, c in zip(mass, com, strict=True)))
        object.__setattr__(self, "_joins", tuple(self.joins.tolist()))
        # per (part, supporter): (area, area-weighted x, area-weighted y) of its patches, for load sharing
        object.__setattr__(self, "_patch_moments", tuple(
            {j: _moments(pts) for j, pts in per.items()} for per in corners))
        object.__setattr__(self, "_state_cache", {})
        object.__setattr__(self, "_cluster_cache", {})

    @property
    def num_parts(self) -> int:
        return self._n

    # ------------------------------------------------------------------ the rule
    def clusters(self, state: int) -> tuple[int, ...]:
        """The rigid bodies of ``state``: bitmasks, in the order of their lowest member."""
        out = []
        rest = int(state)
        joins = self._joins
        while rest:
            low = rest & -rest
            comp = frontier = low
            while frontier:
                bit = frontier & -frontier
                frontier ^= bit
                new = joins[bit.bit_length() - 1] & state & ~comp
                comp |= new
                frontier |= new
            out.append(comp)
            rest &= ~comp
        return tuple(out)

    def is_stable(self, cluster: int, state: int) -> bool:
        """Whether ``cluster`` (a rigid body of ``state``) stands on the table and the other placed parts by its own
        weight (without the loads resting on it; :meth:`hold_state` adds them unless ``pass_loads`` is False)."""
        members = _bits(cluster)
        supporters = 0
        for i in members:
            supporters |= self._sup[i]
        key = (cluster, supporters & state & ~cluster)
        hit = self._cluster_cache.get(key)
        if hit is not None:
            return hit
        outside = key[1] | (1 << self._n)  # the table always supports
        mass = mx = my = 0.0
        for i in members:
            mass += self._mass[i]
            mx += self._mxy[i][0]
            my += self._mxy[i][1]
        points: list[tuple[float, float]] = []
        for i in members:
            for j, pts in self._corners[i].items():
                if (outside >> j) & 1:
                    points.extend(pts)
        ok = mass > 0 and _inside(mx / mass, my / mass, points, self.eps_mm)
        if len(self._cluster_cache) < 1 << 18:
            self._cluster_cache[key] = ok
        return ok

    def hold_state(self, state: int) -> HoldState:
        """Held clusters, their parts and their holders in ``state`` (memoised per state)."""
        state = int(state)
        hit = self._state_cache.get(state)
        if hit is not None:
            return hit
        clusters = self.clusters(state)
        unstable = self._unstable_with_loads(clusters, state) if self.pass_loads else \
            [c for c in clusters if not self.is_stable(c, state)]
        held = holders = 0
        for c in unstable:
            held |= c
            holders |= 1 << max(_bits(c), key=lambda i: (*self._grip_key[i], -i))
        hs = HoldState(held, holders, len(unstable), tuple(unstable))
        if len(self._state_cache) < 1 << 18:
            self._state_cache[state] = hs
        return hs

    def _supports_of(self, clusters: tuple[int, ...], state: int) -> list[dict[int, list[int]]]:
        """Per cluster: the members whose patches rest on each supporting cluster (``-1``: the table), as
        ``{supporter: [(member, supporter part index or N), ...]}``."""
        n = self._n
        owner = {}
        for k, c in enumerate(clusters):
            for i in _bits(c):
                owner[i] = k
        out = []
        for k, c in enumerate(clusters):
            per: dict[int, list] = {}
            for i in _bits(c):
                for j in self._corners[i]:
                    if j == n:
                        per.setdefault(-1, []).append((i, j))
                    elif (state >> j) & 1 and owner[j] != k:
                        per.setdefault(owner[j], []).append((i, j))
            out.append(per)
        return out

    def _unstable_with_loads(self, clusters: tuple[int, ...], state: int) -> list[int]:
        supports = self._supports_of(clusters, state)
        if all(set(per) <= {-1} for per in supports):  # nothing rests on a placed cluster: no loads
            return [c for c in clusters if not self.is_stable(c, state)]
        loads: list[list[tuple[float, float, float]]] = [[] for _ in clusters]
        unstable = []
        for k in _top_down(supports):
            m = mx = my = 0.0
            for i in _bits(clusters[k]):
                m += self._mass[i]
                mx += self._mxy[i][0]
                my += self._mxy[i][1]
            for w, x, y in loads[k]:
                m, mx, my = m + w, mx + w * x, my + w * y
            per = supports[k]
            corners = [p for pairs in per.values() for i, j in pairs for p in self._corners[i][j]]
            if m <= 0 or not _inside(mx / m, my / m, corners, self.eps_mm):
                unstable.append(clusters[k])
                continue
            _share(loads, per, self._patch_moments, m, mx / m, my / m)
        return sorted(unstable, key=lambda c: c & -c)

    def held_parts(self, state: int) -> int:
        """Bitmask of the parts in held clusters of ``state``."""
        return self.hold_state(state).held_parts

    def holder_parts(self, state: int) -> int:
        """Bitmask of the parts gripped by a holder in ``state`` (one per held cluster: its heaviest part off the table)."""
        return self.hold_state(state).holder_parts

    def num_held(self, state: int) -> int:
        """Number of held clusters in ``state``."""
        return self.hold_state(state).num_held

    # ------------------------------------------------------------------ serialisation
    def to_arrays(self) -> dict[str, np.ndarray]:
        """The facts as a flat dict of numpy arrays (``eps_mm`` as a 0-d float array)."""
        out = {name: np.asarray(getattr(self, name)) for name in _ARRAY_FIELDS}
        out["eps_mm"] = np.asarray(self.eps_mm, dtype=np.float64)
        out["pass_loads"] = np.asarray(self.pass_loads, dtype=bool)
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> StabilityFacts:
        """Inverse of :meth:`to_arrays`."""
        return cls(
            mass=np.asarray(arrays["mass"], dtype=np.float64).copy(),
            com=np.asarray(arrays["com"], dtype=np.float64).copy(),
            is_bracket=np.asarray(arrays["is_bracket"], dtype=bool).copy(),
            joins=np.asarray(arrays["joins"], dtype=np.int64).copy(),
            patches=np.asarray(arrays["patches"], dtype=np.float64).copy(),
            eps_mm=float(arrays["eps_mm"]),
            pass_loads=bool(arrays.get("pass_loads", True)),
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StabilityFacts):
            return NotImplemented
        return (self.eps_mm, self.pass_loads) == (other.eps_mm, other.pass_loads) and all(
            np.array_equal(getattr(self, f), getattr(other, f), equal_nan=f in ("mass", "com", "patches"))
            for f in _ARRAY_FIELDS)

    def __hash__(self) -> int:
        return hash((self.mass.tobytes(), self.joins.tobytes(), self.patches.shape, self.eps_mm))

    def __getstate__(self):
        return self.to_arrays()

    def __setstate__(self, arrays):
        fresh = StabilityFacts.from_arrays(arrays)
        for name in (*_ARRAY_FIELDS, "eps_mm", "pass_loads"):
            object.__setattr__(self, name, getattr(fresh, name))
        self.__post_init__()


def _moments(corners: list[tuple[float, float]]) -> tuple[float, float, float]:
    """(area, area * centroid x, area * centroid y) of rectangles given by their corners (four each)."""
    a = ax = ay = 0.0
    for r in range(0, len(corners), 4):
        (x0, y0), (x1, y1) = corners[r], corners[r + 2]
        area = (x1 - x0) * (y1 - y0)
        a, ax, ay = a + area, ax + area * (x0 + x1) / 2, ay + area * (y0 + y1) / 2
    return a, ax, ay


def _top_down(supports: list[dict[int, list]]) -> list[int]:
    """Cluster indices, each before every cluster it rests on (Kahn's order; a cycle of clusters resting
    on each other is broken at its lowest index)."""
    above = [0] * len(supports)
    for per in supports:
        for t in per:
            if t >= 0:
                above[t] += 1
    order, left = [], set(range(len(supports)))
    ready = [k for k, a in enumerate(above) if a == 0]
    while left:
        k = ready.pop(0) if ready else min(left)
        if k not in left:
            continue
        left.discard(k)
        order.append(k)
        for t in supports[k]:
            if t >= 0 and t in left:
                above[t] -= 1
                if above[t] == 0:
                    ready.append(t)
    return order


def _share(loads: list[list[tuple[float, float, float]]], per: dict[int, list], moments, m: float,
           x: float, y: float) -> None:
    """Pass a stable cluster's load ``m`` at ``(x, y)`` down to the clusters in ``per`` (its supports)."""
    below = [t for t in per if t >= 0]
    if not below:
        return
    if len(per) == 1:
        loads[below[0]].append((m, x, y))
        return
    cents, weight = {}, {}
    for t, pairs in per.items():
        a = ax = ay = 0.0
        for i, j in pairs:
            da, dx, dy = moments[i][j]
            a, ax, ay = a + da, ax + dx, ay + dy
        cents[t] = (ax / a, ay / a)
        weight[t] = 1.0 / (1e-3 + ((cents[t][0] - x) ** 2 + (cents[t][1] - y) ** 2) ** 0.5)
    total = sum(weight.values())
    for t in below:
        loads[t].append((m * weight[t] / total, *cents[t]))


def _bits(mask: int) -> list[int]:
    out = []
    while mask:
        low = mask & -mask
        out.append(low.bit_length() - 1)
        mask ^= low
    return out


def stability_facts(assembly, eps_mm: float = 0.5, pass_loads: bool = True) -> StabilityFacts:
    """The :class:`StabilityFacts` of an :class:`asp_gym.assembly3d.Assembly3D`.

    Reads ``parts[i].mass_kg``, ``parts[i].com_mm``, ``touching`` and ``contact_patches(i)`` (key ``-1``
    is the table; a value is one rectangle or a list of rectangles).
    """
    from asp_gym.parts import PartType

    n = assembly.num_parts
    is_bracket = np.array([p.type == PartType.ANGLE_BRACKET for p in assembly.parts], dtype=bool)
    touching = np.asarray(assembly.touching, dtype=bool)
    joinable = touching & (is_bracket[:, None] | is_bracket[None, :])
    np.fill_diagonal(joinable, False)
    joins = np.array([sum(1 << j for j in range(n) if joinable[i, j]) for i in range(n)], dtype=np.int64)
    rects: dict[tuple[int, int], list[tuple[float, ...]]] = {}
    for i in range(n):
        for j, value in assembly.contact_patches(i).items():
            seq = [value] if np.ndim(value) == 1 else list(value)
            rects[(i, n if j == -1 else int(j))] = [tuple(float(v) for v in r) for r in seq]
    r_max = max((len(v) for v in rects.values()), default=1)
    patches = np.full((n, n + 1, r_max, 4), np.nan)
    for (i, j), seq in rects.items():
        patches[i, j, :len(seq)] = seq
    return StabilityFacts(
        mass=np.array([float(p.mass_kg) for p in assembly.parts]),
        com=np.array([np.asarray(p.com_mm, dtype=np.float64) for p in assembly.parts]).reshape(n, 3),
        is_bracket=is_bracket, joins=joins, patches=patches, eps_mm=float(eps_mm), pass_loads=bool(pass_loads),
    )
