"""The facts and results the 3D level's checker (:mod:`asp_gym.sim.checker3d`) returns, and the support facts of
a layout: which parts touch (``neighbours``) and which stand on the table (``grounded``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from asp_gym.core import FailureReason
from asp_gym.sim.motion3d import BRACKET_TYPE, PartPose

__all__ = ["FramesFacts", "DirectCheck", "Motion3D", "poses_of", "contact_facts", "support_facts3d"]


def poses_of(assembly) -> tuple[PartPose, ...]:
    """The part geometry of an ``Assembly3D`` (or a sequence of :class:`PartPose`, returned as a tuple)."""
    parts = getattr(assembly, "parts", assembly)
    return tuple(p if isinstance(p, PartPose) else PartPose.of(p) for p in parts)


def _overlap(a0: float, a1: float, b0: float, b1: float) -> bool:
    return min(a1, b1) - max(a0, b0) > 1e-6


def support_facts3d(assembly, poses: tuple[PartPose, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``neighbours`` and ``grounded`` from an ``Assembly3D``'s ``touching`` / ``on_table``, else
    :func:`contact_facts` of the poses."""
    if not (hasattr(assembly, "touching") and hasattr(assembly, "on_table")):
        return contact_facts(poses)
    n = len(poses)
    t = np.asarray(assembly.touching, dtype=bool)
    nb = (t.astype(np.int64) << np.arange(n, dtype=np.int64)[None, :]).sum(axis=1)
    types = np.array([p.type for p in poses])
    return nb, np.asarray(assembly.on_table, dtype=bool) & (types != BRACKET_TYPE)


def contact_facts(poses: Sequence[PartPose]) -> tuple[np.ndarray, np.ndarray]:
    """``neighbours`` (N,) int64 bitmasks (collision boxes sharing a face patch of positive area) and
    ``grounded`` (N,) bool (a collision box on the table and not a bracket) of a layout."""
    n = len(poses)
    nb = np.zeros(n, dtype=np.int64)
    for i in range(n):
        for j in range(i + 1, n):
            for a in poses[i].boxes_mm:
                for b in poses[j].boxes_mm:
                    for ax in range(3):
                        o = [k for k in range(3) if k != ax]
                        face = abs(a[2 * ax + 1] - b[2 * ax]) < 1e-6 or abs(b[2 * ax + 1] - a[2 * ax]) < 1e-6
                        if face and all(_overlap(a[2 * k], a[2 * k + 1], b[2 * k], b[2 * k + 1]) for k in o):
                            nb[i] |= 1 << j
                            nb[j] |= 1 << i
    grounded = np.array([p.type != BRACKET_TYPE and any(abs(b[4]) < 1e-6 for b in p.boxes_mm) for p in poses])
    return nb, grounded


@dataclass(frozen=True)
class FramesFacts:
    """The per-(part, grasp) facts of one assembly (``K`` = most grasps of any part; padding unreachable).

    :param reachable: ``(N, K)`` bool.
    :param blocked_by: ``(N, K)`` int64 bitmasks of parts touched along the motion.
    :param holder_blocked: ``(N, K)`` int64: bit ``h`` when the holder of part ``h`` is touched.
    :param neighbours: ``(N,)`` int64 bitmasks of touching parts.
    :param grounded: ``(N,)`` bool: touches the table and is not a bracket.
    :param variant_names: per part, its grasp names.
    """

    reachable: np.ndarray
    blocked_by: np.ndarray
    holder_blocked: np.ndarray
    neighbours: np.ndarray
    grounded: np.ndarray
    variant_names: tuple[tuple[str, ...], ...]

    def table(self, assembly, hold_budget: int = 1):
        """The ``asp_gym.core3d.FramesValidityTable`` of these facts and ``assembly``'s stability facts."""
        from asp_gym.core3d import FramesValidityTable
        from asp_gym.stability import stability_facts

        return FramesValidityTable(reachable=self.reachable, blocked_by=self.blocked_by,
                                   holder_blocked=self.holder_blocked, neighbours=self.neighbours,
                                   grounded=self.grounded, stability=stability_facts(assembly),
                                   hold_budget=int(hold_budget), variant_names=self.variant_names)


@dataclass(frozen=True)
class DirectCheck:
    """The pairwise part of one placement checked in a scene of exactly the placed parts and given holders.

    :param valid: reachable, supported and some grasp free of placed parts and holders.
    :param reason: why not (None when valid); stability and the hold budget are not checked here.
    :param free_variants: grasps that are reachable and touch nothing.
    :param blocking_parts: placed parts touched by some reachable grasp.
    :param holder_parts: parts whose (given) holder is touched by some reachable grasp.
    """

    valid: bool
    reason: FailureReason | None
    free_variants: tuple[int, ...]
    blocking_parts: tuple[int, ...]
    holder_parts: tuple[int, ...]


@dataclass(frozen=True)
class Motion3D:
    """The joint path of one placement (for rendering): ``q`` ``(P, 7)`` [rad], ``fingers`` ``(P,)`` [m],
    ``held`` ``(P,)`` bool (the part is in the gripper), ``phase`` ``(P,)`` str."""

    q: np.ndarray
    fingers: np.ndarray
    held: np.ndarray
    phase: tuple[str, ...]
