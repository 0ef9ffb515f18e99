"""The 3D level's transit check: conservative advancement along a joint-space line (the method:
:mod:`asp_gym.sim.checker3d`'s module docstring).

A pair's distance can shrink per unit of the path parameter by at most ``sum_j |dq_j| R[c, j]`` over the joints
that move one geom relative to the other, ``c`` the (higher) link: joints ``1 .. c`` for an obstacle or the table,
``lo + 1 .. hi`` for a self pair (``R``: :meth:`FramesChecker._link_reach`; the held part is link 7).

Obstacles and the table against link 7 (the gripper, fingers and held part: the pairs that set almost every step)
use a bound from the pose at the sample instead (:class:`HandBound`): a point ``p`` of link 7 moves at
``|dp/ds| <= sum_j |dq_j| dist(p, axis_j)``; its distance from joint ``j``'s axis changes only through the joints
``i > j``, at most at ``B_j = sum_{i > j} |dq_i| R[7, i]``; so over ``[s, s + h]`` it moves at most
``A h + Q h^2 / 2`` with ``A = sum_j |dq_j| r_j(s)`` (``r_j``: the largest distance of a link-7 geom's bounding
sphere from axis ``j`` at ``s``) and ``Q = sum_j |dq_j| B_j``; the same growth bound gives ``A(s) <= A(s0) + Q (s -
s0)``, so ``A`` is recomputed only when that has grown by a quarter. A step never exceeds the cap ``h_max`` (pairs
without a contact are at least the margin apart), so the hand's pairs move at most at ``A + Q h_max`` within it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from asp_gym.sim.scene3d import Scene3D

__all__ = ["HAND_CLASS", "HandBound", "pair_rates", "advance", "run_samples"]

HAND_CLASS = 8
"""Pair class (:attr:`Scene3D.pair_class`) of an obstacle or the table against link 7."""

Contacts = Callable[[np.ndarray], tuple[bool, np.ndarray, np.ndarray, np.ndarray]]
"""Set the arm joints, collide: ``(terminal, owners3, dists, classes)`` (``FramesChecker._contacts``)."""


class HandBound:
    """The motion bound of link 7 along the rest of a transit, from the pose at a sample (module docstring).

    :param sc: the scene (its data holds the pose of the sample when :meth:`rate_now` is called).
    :param dq: the transit's joint displacement (7,) [rad].
    :param R7: straight-arm bounds of link 7 from each joint's axis (7,) [m].
    """

    def __init__(self, sc: Scene3D, dq: np.ndarray, R7: np.ndarray, refresh: float = 1.25) -> None:
        m, d = sc.model, sc.data
        self.xpos, self.xanchor, self.xaxis = d.geom_xpos, d.xanchor, d.xaxis  # views into the data
        self.jnt = sc.arm_joints
        self.geoms = np.flatnonzero((sc.chain == 7) & (m.geom_contype != 0))
        self.rb = m.geom_rbound[self.geoms][None, :]
        self.adq = np.abs(dq)
        B = np.concatenate([np.cumsum((self.adq * R7)[::-1])[::-1][1:], [0.0]])
        self.Q = float(self.adq @ B)
        self.refresh = float(refresh)
        self._s, self._A = np.inf, 0.0  # no sample yet

    def rate_now(self) -> float:
        """``A``: the speed bound of link 7 at the pose in the scene's data [m per unit path parameter]."""
        rel = self.xpos[self.geoms][None, :, :] - self.xanchor[self.jnt][:, None, :]  # (7, G, 3)
        along = rel @ self.xaxis[self.jnt][:, :, None]  # (7, G, 1)
        perp2 = (rel * rel).sum(axis=2) - along[:, :, 0] ** 2
        return float(self.adq @ (np.sqrt(np.maximum(perp2, 0.0)) + self.rb).max(axis=1))

    def rate_at(self, s: float) -> float:
        """A speed bound at the sample ``s`` (the scene's data at its pose): ``A(s0) + Q (s - s0)`` from the last
        sample ``s0`` where :meth:`rate_now` ran (the speed's growth bound), refreshed when that grew by the factor
        ``refresh``."""
        A = self._A + self.Q * (s - self._s) if self._s <= s else np.inf
        if not A <= self.refresh * self._A:
            self._s, self._A = s, self.rate_now()
            A = self._A
        return A

    def reach(self, A: float, d: float) -> float:
        """The largest ``h`` with ``A h + Q h^2 / 2 <= d``."""
        if self.Q <= 0.0:
            return d / A if A > 0.0 else np.inf
        return 2.0 * d / (A + np.sqrt(A * A + 2.0 * self.Q * d))


def pair_rates(R: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Per pair class (81,): the straight-arm bound of its distance's shrink rate (module docstring)."""
    cw = np.concatenate([np.zeros((8, 1)), np.cumsum(np.abs(dq)[None, :] * R, axis=1)], axis=1)  # (8, 8)
    rate = np.zeros((9, 9))  # [lower link + 1, higher link + 1]; lower -1: an obstacle or the table
    for hi in range(2, 8):
        rate[0, hi + 1] = cw[hi, hi]
        for lo in range(2, hi):
            rate[lo + 1, hi + 1] = cw[hi, hi] - cw[hi, lo]
    return rate.ravel()


def advance(contacts: Contacts, sc: Scene3D, q0: np.ndarray, dq: np.ndarray, R: np.ndarray, margin_m: float,
            touch_m: float) -> tuple[np.ndarray, bool, set[int]]:
    """Conservative advancement along ``q0 + s dq``, ``s`` in [0, 1]: ``(samples, reached, touched owners)``.

    ``R`` (8, 7) are the straight-arm bounds (row 7 covering the held part). A pair closer than ``touch_m`` at a
    sample counts as touching; from a sample the next one is as far as no untouched pair can close its gap."""
    rate = pair_rates(R, dq)
    far = float(np.delete(rate, HAND_CLASS).max())  # every class but the hand's
    cap_far = margin_m / far if far > 0.0 else np.inf
    inv = 1.0 / np.maximum(rate, 1e-12)  # links moved by no joint: never closer
    hand = HandBound(sc, dq, R[7])
    samples: list[float] = []
    s, touched = 0.0, np.zeros(int(sc.owner.max()) + 4, dtype=bool)  # owner + 3 -> touched (0: never set)
    moving = bool(np.any(dq))
    while True:
        samples.append(s)
        terminal, own3, dist, cls = contacts(q0 + s * dq)
        if terminal:
            return np.array(samples), False, set()
        if own3.size:
            touched[own3[dist < touch_m]] = True
        if s >= 1.0 or not moving:
            return np.array(samples), True, set((np.flatnonzero(touched) - 3).tolist())
        A = hand.rate_at(s)
        step = min(cap_far, hand.reach(A, margin_m))
        if own3.size:
            live = ~touched[own3]
            if live.any():
                inv[HAND_CLASS] = 1.0 / max(A + hand.Q * step, 1e-12)
                step = min(step, float((dist[live] * inv[cls[live]]).min()))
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
