"""The 3D level's transit check: conservative advancement along a joint-space line ``q(s) = q0 + s dq``,
``s`` in [0, 1] (used by :mod:`asp_gym.sim.checker3d`).

From a sample where every not-yet-touched pair is at least its MuJoCo contact distance ``d`` apart (pairs without
a contact: at least the margin), the next sample is as far as no pair can close its gap in between:

* *self pairs* (links ``lo < hi``): their distance shrinks per unit ``s`` at most at ``sum_{lo < j <= hi} |dq_j|
  R[hi, j]`` (``R``: straight-arm bounds, :meth:`FramesChecker._link_reach`), so ``h <= d / rate``;
* *an obstacle or the table against any link* (gripper, fingers and held part: link 7): every geom point ``p``
  moves at ``dp/ds = v0_c + omega_c x p`` with ``omega_c = sum_{j <= c} dq_j a_j`` and ``v0_c = -sum_{j <= c} dq_j
  a_j x o_j`` (axes ``a_j`` and anchors ``o_j`` at the sample), so at the sample every point of a geom is at most
  ``|v(centre)| + |omega| rbound`` fast: ``V(s)``, the largest over the robot and held geoms
  (:meth:`LinkBounds.rate_now`). Along the line the speed grows at most at ``Q = max_c sum_{j <= c} |dq_j| (2 W_j
  P[c, j] + sum_{j <= i <= c} |dq_i| R[c, i])`` (``W_j = sum_{i < j} |dq_i|`` turns axis ``j``; ``P``: straight-arm
  distances from a pivot on each axis), so over ``[s, s + h]`` a point moves at most ``V h + Q h^2 / 2``, and
  ``V(s') <= V(s) + Q (s' - s)``: ``V`` is recomputed only when that bound has grown by half
  (:meth:`LinkBounds.rate_at`).

The step is capped where the margin could be closed (then pairs without a contact may come into range), and within
the cap the obstacle pairs shrink at most at ``V + Q h_cap``. A pair within ``touch_m`` at a sample counts as
touching and no longer limits the step; its obstacle is then switched off for the rest of the transit
(:class:`Probe`), which changes no sample and no fact (``tests/asp_gym/sim/test_checker3d_reference.py``).
``tests/asp_gym/sim/test_transit3d.py`` checks the bound against dense finite displacements;
``tests/asp_gym/sim/test_checker3d.py`` that a dense uniform transit finds no contact the facts miss.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np

from asp_gym.sim.scene3d import Scene3D

__all__ = ["LINKS", "OBSTACLE_CLASSES", "LinkBounds", "pair_rates", "Probe", "advance", "run_samples"]

LINKS = np.arange(2, 8)
"""The arm links with collision geoms (link 7: with the gripper, fingers and held part)."""

OBSTACLE_CLASSES = LINKS + 1
"""Pair classes (:attr:`Scene3D.pair_class`) of an obstacle or the table against each of :data:`LINKS`."""

Contacts = Callable[[np.ndarray], tuple[bool, np.ndarray, np.ndarray, np.ndarray]]
"""Set the arm joints, collide: ``(terminal, owners3, dists, classes)`` (``FramesChecker._contacts``)."""


_kinematics, _collision, _min = mujoco.mj_kinematics, mujoco.mj_collision, np.minimum.reduce

_EPS = np.zeros((3, 3, 3))
_EPS[0, 1, 2] = _EPS[1, 2, 0] = _EPS[2, 0, 1] = 1.0
_EPS[0, 2, 1] = _EPS[2, 1, 0] = _EPS[1, 0, 2] = -1.0


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of two (n, 3) arrays (``np.cross`` without its per-call overhead)."""
    return np.einsum("ijk,nj,nk->ni", _EPS, a, b)


_BEFORE = (np.arange(7)[None, :] < np.arange(8)[:, None]).astype(np.float64)
"""``_BEFORE[c, j]``: joint ``j + 1`` comes before link ``c`` (1.0, else 0.0)."""


class LinkBounds:
    """A speed bound of every point of the arm links, the gripper and the held part along the rest of a transit,
    from the pose at a sample (module docstring).

    :param sc: the scene (its data holds the pose of the sample when :meth:`rate_now` is called).
    :param dq: the transit's joint displacement (7,) [rad].
    :param R: straight-arm bounds (8, 7) of the distance from each joint's axis (row 7 covering the held part) [m].
    :param P: the same from each joint's pivot (a point of its axis fixed to the link before it) [m].
    :param refresh: recompute when the growth bound has grown the rate by this factor.
    """

    def __init__(self, sc: Scene3D, dq: np.ndarray, R: np.ndarray, P: np.ndarray, refresh: float = 1.5) -> None:
        m, d = sc.model, sc.data
        self.xpos, self.xanchor, self.xaxis = d.geom_xpos, d.xanchor, d.xaxis  # views into the data
        self.jnt = sc.arm_joint_index
        self.geoms = np.flatnonzero((sc.chain >= 2) & (m.geom_contype != 0))
        # moved[g, j]: joint j + 1 moves geom g (joints 1 .. its link)
        self.moved = (np.arange(7)[None, :] < sc.chain[self.geoms][:, None]).astype(np.float64)
        self.rb = m.geom_rbound[self.geoms]
        self.dq = np.asarray(dq, dtype=np.float64)
        adq = np.abs(self.dq)
        W = np.concatenate([[0.0], np.cumsum(adq)[:-1]])  # W_j: joints before j turn axis j
        # per link c, over the joints j < c: sum_{j <= i < c} |dq_i| R[c, i] (zeros first past c: the same sums)
        tail = np.cumsum((adq * R * _BEFORE)[:, ::-1], axis=1)[:, ::-1]
        inner = 2.0 * W * P + tail
        Q = 0.0
        for c in LINKS.tolist():
            Q = max(Q, float(adq[:c] @ inner[c, :c]))
        self.Q = Q
        self.refresh = float(refresh)
        self._s, self._A, self._ds = np.inf, 0.0, -1.0  # no sample yet
        self._dq_col = self.dq[:, None]
        self._turn = np.empty((7, 6))  # per joint: dq_j a_j | dq_j a_j x o_j

    def rate_now(self) -> float:
        """``V``: the largest speed bound ``|v(centre)| + |omega| rbound`` of a robot or held geom at the pose in
        the scene's data [m per unit path parameter] (a geom's bounding sphere covers it)."""
        turn = self._turn
        np.multiply(self._dq_col, self.xaxis[self.jnt], out=turn[:, :3])
        np.einsum("ijk,nj,nk->ni", _EPS, turn[:, :3], self.xanchor[self.jnt], out=turn[:, 3:])
        ov = self.moved.dot(turn)  # per geom (G, 6): omega | -v0 (sums over the joints that move it)
        np.subtract(_cross(ov[:, :3], self.xpos.take(self.geoms, axis=0)), ov[:, 3:], out=ov[:, 3:])
        ov = ov.reshape(-1, 2, 3)  # omega | v0 + omega x p
        norms = np.einsum("gij,gij->gi", ov, ov)
        np.sqrt(norms, out=norms)  # |omega|, |v|
        return float((norms[:, 1] + norms[:, 0] * self.rb).max())

    def rate_at(self, s: float) -> float:
        """A speed bound at the sample ``s`` (the scene's data at its pose): ``A(s0) + Q (s - s0)`` from the last
        sample ``s0`` where :meth:`rate_now` ran (the speed's growth bound), refreshed once that would grow by
        more than the factor ``refresh``."""
        if 0.0 <= s - self._s <= self._ds:
            return self._A + self.Q * (s - self._s)
        self._s, self._A = s, self.rate_now()
        self._ds = (self.refresh - 1.0) * self._A / self.Q if self.Q > 0.0 else np.inf
        return self._A

    def reach(self, A: float, d: float) -> float:
        """The largest ``h`` with ``A h + Q h^2 / 2 <= d``."""
        if d <= 0.0:
            return 0.0
        return 2.0 * d / (A + math.sqrt(A * A + 2.0 * self.Q * d)) if A > 0.0 or self.Q > 0.0 else np.inf


def pair_rates(R: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Per pair class (81,): the straight-arm bound of its distance's shrink rate (module docstring)."""
    cw = np.concatenate([np.zeros((8, 1)), np.cumsum(np.abs(dq)[None, :] * R, axis=1)], axis=1)  # (8, 8)
    rate = np.zeros((9, 9))  # [lower link + 1, higher link + 1]; lower -1: an obstacle or the table
    for hi in range(2, 8):
        rate[0, hi + 1] = cw[hi, hi]
        for lo in range(2, hi):
            rate[lo + 1, hi + 1] = cw[hi, hi] - cw[hi, lo]
    return rate.ravel()


class Probe:
    """Sets the arm joints in a scene and collides, for one motion at fixed finger joints: per contact its pair key
    (an index into the scene's flat pair tables) and distance. Obstacles can be switched off for the rest of the
    motion (:meth:`switch_off`; :meth:`restore` switches them back on): a touched obstacle no longer changes a
    transit's step or facts, so its narrow-phase tests are skipped. The same contacts, faster than
    ``FramesChecker._contacts``.

    :param sc: the scene (the held set chosen).
    :param fingers: both finger joints [m].
    """

    def __init__(self, sc: Scene3D, fingers: float) -> None:
        self.sc, self.m, self.d = sc, sc.model, sc.data
        self.arm, self.key = sc.arm_index, sc.pair_key.astype(np.int32)  # as MuJoCo's geom ids: a faster product
        self.own3, self.cls = sc.pair_owner3_flat, sc.pair_class_flat
        self.fingers = sc.finger_index
        self.set_fingers(fingers)
        self._off: list[np.ndarray] = []

    def set_fingers(self, fingers: float) -> None:
        """Set both finger joints [m] (they stay until set again)."""
        self.d.qpos[self.fingers] = fingers

    def at(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Contacts at the arm joints ``q``: ``(keys, distances [m])``, or None when there are none."""
        m, d = self.m, self.d
        d.qpos[self.arm] = q
        _kinematics(m, d)
        _collision(m, d)
        if not d.ncon:
            return None
        con = d.contact
        return con.geom.dot(self.key), con.dist

    def on_line(self, q0: np.ndarray, dq: np.ndarray) -> Callable[[float], tuple[np.ndarray, np.ndarray] | None]:
        """:meth:`at` ``q0 + s dq`` as a function of ``s`` (the joints written in place when they are contiguous)."""
        if not isinstance(self.arm, slice):
            return lambda s: self.at(q0 + s * dq)
        m, d, key, q, sdq = self.m, self.d, self.key, self.d.qpos[self.arm], np.empty(len(dq))

        def at_s(s: float) -> tuple[np.ndarray, np.ndarray] | None:
            np.add(q0, np.multiply(dq, s, out=sdq), out=q)
            _kinematics(m, d)
            _collision(m, d)
            if not d.ncon:
                return None
            con = d.contact
            return con.geom.dot(key), con.dist

        return at_s

    def switch_off(self, owners3: np.ndarray) -> None:
        """Switch off the geoms of obstacle owners (owner + 3, as :attr:`Scene3D.pair_owner3`) until
        :meth:`restore`."""
        geoms = self.sc.owner3_geoms
        gids = np.concatenate([geoms[o] for o in owners3.tolist()])
        gids = gids[self.m.geom_conaffinity[gids] != 0]
        self.m.geom_conaffinity[gids] = 0
        self._off.append(gids)

    def restore(self) -> None:
        """Switch the geoms of :meth:`switch_off` back on."""
        for gids in self._off:
            self.m.geom_conaffinity[gids] = 1
        self._off.clear()


def advance(probe: Probe, sc: Scene3D, q0: np.ndarray, dq: np.ndarray, R: np.ndarray, P: np.ndarray,
            margin_m: float, touch_m: float) -> tuple[np.ndarray, bool, set[int]]:
    """Conservative advancement along ``q0 + s dq``, ``s`` in [0, 1]: ``(samples, reached, touched owners)``.

    ``R``, ``P`` (8, 7) are the straight-arm bounds (:class:`LinkBounds`; row 7 covering the held part). A pair
    closer than ``touch_m`` at a sample counts as touching; from a sample the next one is as far as no untouched
    pair can close its gap. A table or self pair that close ends the motion unreached. Touched obstacles are
    switched off for the rest of the transit (their contacts would not limit a step any more)."""
    try:
        return _advance(probe, sc, q0, dq, R, P, margin_m, touch_m)
    finally:
        probe.restore()


def _advance(probe: Probe, sc: Scene3D, q0: np.ndarray, dq: np.ndarray, R: np.ndarray, P: np.ndarray,
             margin_m: float, touch_m: float) -> tuple[np.ndarray, bool, set[int]]:
    rate = pair_rates(R, dq)
    rate[OBSTACLE_CLASSES] = 0.0
    far = float(rate.max())  # self pairs
    cap_far = margin_m / far if far > 0.0 else np.inf
    inv = 1.0 / np.maximum(rate, 1e-12)  # links moved by no joint: never closer
    links = LinkBounds(sc, dq, R, P)
    lo, hi = int(OBSTACLE_CLASSES[0]), int(OBSTACLE_CLASSES[-1]) + 1  # contiguous
    own3_of, cls_of, Q = probe.own3, probe.cls, links.Q
    at, rate_at, reach = probe.on_line(q0, dq), links.rate_at, links.reach
    samples: list[float] = []
    s, touched = 0.0, np.zeros(int(sc.owner.max()) + 4, dtype=bool)  # owner + 3 -> touched (0: never set)
    moving = bool(np.any(dq))
    while True:
        samples.append(s)
        hit = at(s)
        fresh = None
        if hit is not None:
            key, dist = hit
            if _min(dist) < touch_m:  # some pair touches
                own3 = own3_of.take(key)
                fresh = own3[dist < touch_m]
                if not fresh.all():  # the table or a self pair (owner 0)
                    return np.array(samples), False, set()
                touched[fresh] = True
        if s >= 1.0 or not moving:
            return np.array(samples), True, set((np.flatnonzero(touched) - 3).tolist())
        A = rate_at(s)
        step = min(cap_far, reach(A, margin_m))
        if hit is not None:
            inv[lo:hi] = 1.0 / max(A + Q * step, 1e-12)
            ratio = dist * inv.take(cls_of.take(key))
            if fresh is not None:  # touched pairs no longer limit the step; earlier ones are switched off
                ratio[touched.take(own3)] = np.inf
                probe.switch_off(np.unique(fresh))  # owner 0 is never here: it ended the motion
            step = min(step, float(_min(ratio)))
        s = min(1.0, s + step)


def run_samples(contacts: Contacts, q0: np.ndarray, dq: np.ndarray, samples: np.ndarray,
                touch_m: float) -> tuple[bool, set[int]]:
    """The same motion at given samples: ``(reached, touched owners)``."""
    touched: set[int] = set()
    for s in samples.tolist():
        terminal, own3, dist, _ = contacts(q0 + s * dq)
        if terminal:
            return False, set()
        touched.update((own3[dist < touch_m] - 3).tolist())
    return True, touched
