"""An independent reference of ``asp_gym.stability``'s rule with loads (numpy, written separately): the
tests hold the library's rule to it.

Every stable cluster passes its weight, with the weight it carries, down to the clusters it rests on, top to
bottom:

* resting on one placed cluster and not on the table: the whole load at its centre of mass;
* resting on several supports: each gets a share inversely proportional to the distance from the load's
  centre of mass to the centroid of its patches (the lever rule for two supports on a line), at that
  centroid; the table's share leaves the system.

Clusters that rest on each other in a cycle are taken in index order.
"""

from __future__ import annotations

import numpy as np

from asp_gym.stability import point_in_hull

__all__ = ["load_aware_held"]

TABLE = -1


def _bits(mask: int) -> list[int]:
    return [i for i in range(mask.bit_length()) if mask >> i & 1]


def _supports(facts, clusters: tuple[int, ...], state: int) -> list[dict[int, list[np.ndarray]]]:
    """Per cluster: its support rectangles per supporting cluster (``TABLE`` for the table)."""
    n = facts.num_parts
    patches = np.asarray(facts.patches)
    owner = {i: k for k, c in enumerate(clusters) for i in _bits(c)}
    out = []
    for k, c in enumerate(clusters):
        per: dict[int, list[np.ndarray]] = {}
        for i in _bits(c):
            for j in range(n + 1):
                if j < n and (not state >> j & 1 or owner[j] == k):
                    continue
                rects = [r for r in patches[i, j] if not np.isnan(r[0])]
                if rects:
                    per.setdefault(TABLE if j == n else owner[j], []).extend(rects)
        out.append(per)
    return out


def _top_down(supports: list[dict[int, list[np.ndarray]]]) -> list[int]:
    """Clusters ordered so that each comes before every cluster it rests on (Kahn's algorithm)."""
    above = [0] * len(supports)
    for per in supports:
        for t in per:
            if t != TABLE:
                above[t] += 1
    order, ready = [], [k for k, a in enumerate(above) if a == 0]
    left = set(range(len(supports)))
    while left:
        k = ready.pop(0) if ready else min(left)  # a cycle: take the lowest index
        if k not in left:
            continue
        left.discard(k)
        order.append(k)
        for t in supports[k]:
            if t != TABLE and t in left:
                above[t] -= 1
                if above[t] == 0:
                    ready.append(t)
    return order


def _centroid(rects: list[np.ndarray]) -> np.ndarray:
    r = np.array(rects)
    area = (r[:, 1] - r[:, 0]) * (r[:, 3] - r[:, 2])
    mid = np.stack([(r[:, 0] + r[:, 1]) / 2, (r[:, 2] + r[:, 3]) / 2], axis=1)
    return (mid * area[:, None]).sum(axis=0) / area.sum()


def load_aware_held(facts, state: int, eps_mm: float = 0.5) -> int:
    """Bitmask of the parts in held clusters of ``state`` when loads are passed down (see the module).

    :param facts: the assembly's :class:`asp_gym.stability.StabilityFacts`.
    :param state: bitmask of the placed parts.
    :param eps_mm: how far inside the support hull the centre of mass must lie [mm].
    """
    clusters = facts.clusters(state)
    supports = _supports(facts, clusters, state)
    mass, com = np.asarray(facts.mass), np.asarray(facts.com)[:, :2]
    loads: list[list[tuple[float, np.ndarray]]] = [[] for _ in clusters]
    held = 0
    for k in _top_down(supports):
        items = [(float(mass[i]), com[i]) for i in _bits(clusters[k])] + loads[k]
        m = sum(w for w, _ in items)
        xy = sum(w * p for w, p in items) / m
        corners = [(x, y) for rects in supports[k].values() for x0, x1, y0, y1 in rects
                   for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]
        if not point_in_hull(float(xy[0]), float(xy[1]), corners, eps_mm):
            held |= clusters[k]
            continue
        below = list(supports[k])
        if below == [TABLE]:
            continue
        if len(below) == 1:
            loads[below[0]].append((m, xy))
            continue
        cents = {t: _centroid(supports[k][t]) for t in below}
        weight = {t: 1.0 / (1e-3 + float(np.hypot(*(cents[t] - xy)))) for t in below}
        total = sum(weight.values())
        for t in below:
            if t != TABLE:
                loads[t].append((m * weight[t] / total, cents[t]))
    return held
