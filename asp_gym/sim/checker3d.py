"""MuJoCo facts of the 3D level: per (part, grasp) its full motion, checked once per assembly.

For every part ``a`` and grasp ``k`` (:func:`~asp_gym.sim.motion3d.grasps_for`) :meth:`FramesChecker.facts`
runs the motion of :mod:`asp_gym.sim.motion3d` in a scene holding every other part and every other part's
holder (:mod:`asp_gym.sim.scene3d`):

* *unreachable* when the closed-form IK fails at an approach pose, MuJoCo kinematics puts the tool off the
  target (0.1 mm / 0.057 deg), or anywhere along the motion the robot or the held part touches the table or the
  robot touches itself (non-adjacent links; the held part counts as robot);
* ``blocked_by[a, k]``: the parts touched anywhere along the motion; ``holder_blocked[a, k]``: the parts whose
  holder volume is touched.

Contacts: at the straight poses (approach, release, retreat) a pair counts when it penetrates (parts, held part
and holders are shrunk by ``shrink_mm``). Along the transit, a joint-space line from the home pose (:data:`~asp_gym.sim.motion3d.HOME_3D_DEG`) to the pre-place
pose, the samples are chosen by conservative advancement: every point of the robot and the held part moves at
most ``B = sum_j |q_pre_j - q_home_j| R_j`` per unit of the path parameter, with ``R_j`` the largest distance of
joint ``j``'s axis from the tcp (:meth:`FramesChecker._joint_reach`) plus the larger of ``reach_extra_m`` (capsule
radii, fingers, palm) and the held part's farthest corner from the tcp; from a
sample whose nearest not-yet-touched obstacle (or the table, or a non-adjacent link) is ``d`` away (MuJoCo
contact distances within the margin ``margin_mm``, else ``margin_mm``), the next sample is ``d / B`` further:
no point can close the gap in between, so no contact is missed; a pair within ``touch_mm`` at a sample counts as
touching (conservative by at most ``touch_mm``). The samples are computed once per (assembly, part, grasp) with
every obstacle present and reused by :meth:`FramesChecker.check_direct`, so the direct check (a scene with only
the placed parts and the given holders) sees every pair at the same poses: it agrees with the table's pairwise
facts exactly (``tests/asp_gym/sim/test_checker3d.py``).

Cost (2-core machine shared by several jobs, CPU time): one pose (kinematics, collision, bookkeeping) ~25-40 us,
of which MuJoCo ~13 us; a transit takes ~50-140 samples. A 7-part table ~80 ms on a hand-built frame and ~190-220
ms on generated frames (``FrameGenerator``), 3 parts ~40-50 ms, 12 parts ~240-500 ms: the per-pose Python
bookkeeping and the sample count dominate.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from asp_gym.core import FailureReason
from asp_gym.sim.ik import TopDownIK
from asp_gym.sim.motion3d import (
    BRACKET_TYPE,
    HOME_3D_DEG,
    Grasp3D,
    PartPose,
    finger_openings_m,
    grasps_for,
    held_boxes_tool,
    straight_targets,
)
from asp_gym.sim.robot import RobotSpec, get_robot
from asp_gym.sim.scene import ROBOT_PREFIX
from asp_gym.sim.scene3d import Scene3D, build_scene3d, enable_held, robot_spec_3d, set_held

__all__ = ["FramesChecker", "FramesFacts", "DirectCheck", "Motion3D", "poses_of", "contact_facts"]

_EMPTY_I, _EMPTY_F, _EMPTY_G = np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 2), dtype=np.int32)


@lru_cache(maxsize=4096)
def _grasps(pose: PartPose, max_opening_mm: float) -> tuple[Grasp3D, ...]:
    return grasps_for(pose, max_opening_mm)


def poses_of(assembly) -> tuple[PartPose, ...]:
    """The part geometry of an ``Assembly3D`` (or a sequence of :class:`PartPose`, returned as a tuple)."""
    parts = getattr(assembly, "parts", assembly)
    return tuple(p if isinstance(p, PartPose) else PartPose.of(p) for p in parts)


def _overlap(a0: float, a1: float, b0: float, b1: float) -> bool:
    return min(a1, b1) - max(a0, b0) > 1e-6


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


@dataclass
class _Straight:
    q: np.ndarray  # (P, 7) approach poses
    ok: bool
    targets: np.ndarray  # (P, 3)
    R: np.ndarray  # (3, 3)
    hold: float
    release: tuple[float, ...]
    held_reach: float  # farthest held-box corner from the tcp [m]


class FramesChecker:
    """Runs the 3D level's robot motions and collision checks (the method: the module docstring).

    :param robot: robot spec or registered name (default ``"iiwa7"``).
    :param shrink_mm: parts, held parts and holders shrink by this per side [mm].
    :param margin_mm: contact margin of robot geoms: the largest transit step gap [mm].
    :param touch_mm: along the transit a pair this close counts as touching [mm].
    :param home_deg: the transit's start pose (7 joint angles) [deg].
    :param reach_extra_m: least distance added to the axis-to-tcp lengths in the transit's displacement bound
        (the capsule radii, fingers and palm lie within 0.1 m of the chain) [m]; the held part's farthest corner
        from the tcp is used when larger.
    """

    def __init__(self, robot: RobotSpec | str | None = None, shrink_mm: float = 0.5, margin_mm: float = 60.0,
                 touch_mm: float = 1.0, reach_extra_m: float = 0.1,
                 home_deg: Sequence[float] = HOME_3D_DEG) -> None:
        self.robot = get_robot(robot)
        self.shrink_mm, self.margin_m, self.touch_m = float(shrink_mm), margin_mm / 1000.0, touch_mm / 1000.0
        self.ik = TopDownIK(self.robot, refine=False)
        self.home_q = np.radians(np.asarray(home_deg, dtype=np.float64))
        if self.home_q.shape != (7,) or not self.ik.kinematics.within_limits(self.home_q[None])[0]:
            raise ValueError(f"home_deg must be 7 joint angles within the limits, got {tuple(home_deg)}")
        self._mjspec = robot_spec_3d(self.robot, self.margin_m)
        self._R = self._joint_reach()
        self.reach_extra_m = float(reach_extra_m)
        self._straight: dict[tuple[PartPose, int], _Straight] = {}
        self._samples: dict[tuple, np.ndarray] = {}

    def _joint_reach(self) -> np.ndarray:
        """Per joint ``j`` the largest distance from its axis to the tcp [m]: ``|tcp - pivot_j|`` in the straight
        zero pose, where the pivot is a point that stays on axis ``j`` (joints 1-2: the shoulder, 3-4: the elbow,
        5-6: the wrist centre; joint 7: the tcp itself, which lies on its axis)."""
        kin = self.ik.kinematics
        d = mujoco.MjData(kin.model)
        mujoco.mj_kinematics(kin.model, d)
        ids = [kin.model.joint(ROBOT_PREFIX + j).id for j in self.robot.arm_joints]
        tcp = d.site_xpos[kin.site_id]
        pivots = [d.xanchor[ids[1]], d.xanchor[ids[1]], d.xanchor[ids[3]], d.xanchor[ids[3]], d.xanchor[ids[5]],
                  d.xanchor[ids[5]], tcp]
        return np.array([np.linalg.norm(tcp - p) for p in pivots])

    def variants(self, part) -> tuple[Grasp3D, ...]:
        """The grasps of a part (``Part3D`` or :class:`PartPose`)."""
        pose = part if isinstance(part, PartPose) else PartPose.of(part)
        return _grasps(pose, float(self.robot.gripper_max_opening_mm))

    # ------------------------------------------------------------------ IK of the straight poses
    def _solve(self, pose: PartPose) -> list[_Straight]:
        grasps = self.variants(pose)
        todo = [k for k in range(len(grasps)) if (pose, k) not in self._straight]
        if todo:
            tr = [straight_targets(pose, grasps[k]) for k in todo]
            res = self.ik.solve_oriented_paths(np.stack([t for t, _ in tr]), np.stack([R for _, R in tr]))
            for i, k in enumerate(todo):
                hold, rel = finger_openings_m(pose, grasps[k])
                reach = max(float(np.linalg.norm(np.abs(c) + h)) for c, h in held_boxes_tool(pose, grasps[k], 0.0))
                self._straight[(pose, k)] = _Straight(res.q[i], bool(res.ok[i].all()), tr[i][0], tr[i][1], hold, rel,
                                                      reach)
        return [self._straight[(pose, k)] for k in range(len(grasps))]

    # ------------------------------------------------------------------ contacts at one pose
    def _contacts(self, sc: Scene3D, row: np.ndarray, fingers: float,
                  limit: float) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray]:
        """Set the pose and collide: ``(terminal, owners, dists, geoms)``: ``terminal`` when the table or a self
        pair is within ``limit``; per contact the obstacle owner (parts ``i``, holders ``N + h``, ``-3`` table /
        self), its distance [m] and its geom pair ``(n, 2)``."""
        m, d = sc.model, sc.data
        d.qpos[sc.arm_qpos] = row
        d.qpos[sc.finger_qpos] = fingers
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        n = d.ncon
        if not n:
            return False, _EMPTY_I, _EMPTY_F, _EMPTY_G
        con = d.contact
        geom, dist = con.geom.copy(), con.dist.copy()
        o1, o2 = sc.owner[geom[:, 0]], sc.owner[geom[:, 1]]
        own = np.maximum(o1, o2)  # obstacles are >= 0 and the robot -1; the table (-2) only meets the robot
        own[own < 0] = -3  # table, self
        return bool((dist[own == -3] < limit).any()), own, dist, geom

    def _tool_ok(self, sc: Scene3D, target: np.ndarray, R: np.ndarray) -> bool:
        d = sc.data
        if np.sum((d.site_xpos[sc.tcp_site] - target) ** 2) > self.ik.pos_tol_m**2:
            return False
        cos = (np.trace(R.T @ d.site_xmat[sc.tcp_site].reshape(3, 3)) - 1.0) / 2.0
        return cos >= np.cos(self.ik.rot_tol_rad)

    def _run_straight(self, sc: Scene3D, st: _Straight) -> tuple[bool, set[int]]:
        """Approach (holding), release, retreat: ``(reached, touched owners)``."""
        touched: set[int] = set()
        enable_held(sc, True)
        steps = [(st.q[i], st.hold, st.targets[i], True) for i in range(len(st.q))]
        steps += [(st.q[-1], f, st.targets[-1], False) for f in st.release]
        steps += [(st.q[i], st.release[-1], st.targets[i], False) for i in range(len(st.q) - 2, -1, -1)]
        for row, fingers, target, holding in steps:
            if not holding:
                enable_held(sc, False)
            terminal, own, dist, _ = self._contacts(sc, row, fingers, 0.0)
            if terminal or not self._tool_ok(sc, target, st.R):
                return False, set()
            touched.update(own[dist < 0.0].tolist())
        return True, touched

    def _advance(self, sc: Scene3D, st: _Straight) -> tuple[np.ndarray, bool, set[int]]:
        """Conservative advancement along the transit (module docstring): samples, reached, touched owners.

        A pair's distance can shrink per unit of the path parameter by at most ``sum_j |dq_j| R_j`` over the
        joints that move one geom relative to the other: every joint for an obstacle or the table, only the
        joints between the two links for a self pair."""
        enable_held(sc, True)
        dq = st.q[0] - self.home_q
        cum = np.concatenate([[0.0], np.cumsum(np.abs(dq) * (self._R + max(self.reach_extra_m, st.held_reach)))])
        full = float(cum[-1])
        # pair_rate[c1 + 1, c2 + 1]: the bound for a geom on link c1 against one on link c2 (-1: not the robot)
        c = np.arange(-1, 8)
        lo, hi = np.minimum.outer(c, c), np.maximum.outer(c, c)
        pair_rate = np.where(lo >= 0, cum[np.maximum(hi, 0)] - cum[np.maximum(lo, 0)], full)
        pair_rate = np.maximum(pair_rate, 1e-12)  # links moved by no joint: never closer (ratio ~ inf)
        chain = sc.chain + 1
        samples = []
        s, touched = 0.0, np.zeros(sc.owner.max() + 4, dtype=bool)  # owner + 3 -> touched
        while True:
            samples.append(s)
            terminal, own, dist, geom = self._contacts(sc, self.home_q + s * dq, st.hold, self.touch_m)
            if terminal:
                return np.array(samples), False, set()
            touched[own[dist < self.touch_m] + 3] = True
            if s >= 1.0 or full <= 0.0:
                return np.array(samples), True, set((np.flatnonzero(touched) - 3).tolist())
            step = self.margin_m / full
            keep = ~touched[own + 3]
            if keep.any():
                g = geom[keep]
                rate = pair_rate[chain[g[:, 0]], chain[g[:, 1]]]
                step = min(step, float((dist[keep] / rate).min()))
            s = min(1.0, s + step)

    def _run_samples(self, sc: Scene3D, st: _Straight, samples: np.ndarray) -> tuple[bool, set[int]]:
        enable_held(sc, True)
        touched: set[int] = set()
        dq = st.q[0] - self.home_q
        for s in samples.tolist():
            terminal, own, dist, _ = self._contacts(sc, self.home_q + s * dq, st.hold, self.touch_m)
            if terminal:
                return False, set()
            touched.update(own[dist < self.touch_m].tolist())
        return True, touched

    # ------------------------------------------------------------------ the facts
    def _full_scene(self, poses: tuple[PartPose, ...]) -> tuple[Scene3D, dict[tuple[int, int], int]]:
        """Every part and holder, and one held set per (part, grasp) (shared by equal boxes): the scene and
        the held-set index of every (part, grasp)."""
        n = len(poses)
        sets, index, where = [], {}, {}
        for a in range(n):
            for k, g in enumerate(self.variants(poses[a])):
                boxes = held_boxes_tool(poses[a], g, self.shrink_mm)
                key = tuple(np.round(np.concatenate([np.r_[c, h] for c, h in boxes]), 9).tolist())
                if key not in index:
                    index[key] = len(sets)
                    sets.append(boxes)
                where[(a, k)] = index[key]
        sc = build_scene3d(self.robot, self._mjspec, poses, present=range(n), holders=range(n),
                           shrink_mm=self.shrink_mm, margin_m=self.margin_m, held_sets=sets)
        return sc, where

    def _variant_facts(self, sc: Scene3D, poses: tuple[PartPose, ...], a: int, k: int,
                       held: int) -> tuple[bool, set[int]]:
        st = self._solve(poses[a])[k]
        if not st.ok:
            return False, set()
        set_held(sc, held)
        reached, touched = self._run_straight(sc, st)
        if not reached:
            return False, set()
        samples, reached, more = self._advance(sc, st)
        self._samples[(poses, a, k)] = samples
        return reached, (touched | more) if reached else set()

    def facts(self, assembly) -> FramesFacts:
        """The per-(part, grasp) facts of an ``Assembly3D`` (or a sequence of :class:`PartPose`)."""
        poses = poses_of(assembly)
        n = len(poses)
        names = tuple(tuple(g.name for g in self.variants(p)) for p in poses)
        K = max(len(v) for v in names)
        reachable = np.zeros((n, K), dtype=bool)
        blocked = np.zeros((n, K), dtype=np.int64)
        holder = np.zeros((n, K), dtype=np.int64)
        sc, where = self._full_scene(poses)
        m = sc.model
        for a in range(n):
            own = sc.part_geoms[a] + [sc.holder_geoms[a]]
            m.geom_conaffinity[own] = 0
            for k in range(len(names[a])):
                reachable[a, k], touched = self._variant_facts(sc, poses, a, k, where[(a, k)])
                for o in touched:
                    if o < n:
                        blocked[a, k] |= 1 << o
                    else:
                        holder[a, k] |= 1 << (o - n)
            m.geom_conaffinity[own] = 1
        if hasattr(assembly, "touching") and hasattr(assembly, "on_table"):
            t = np.asarray(assembly.touching, dtype=bool)
            nb = (t.astype(np.int64) << np.arange(n, dtype=np.int64)[None, :]).sum(axis=1)
            types = np.array([p.type for p in poses])
            grounded = np.asarray(assembly.on_table, dtype=bool) & (types != BRACKET_TYPE)
        else:
            nb, grounded = contact_facts(poses)
        return FramesFacts(reachable, blocked, holder, nb, grounded, names)

    def table(self, assembly, hold_budget: int = 1):
        """The ``FramesValidityTable`` of an ``Assembly3D`` (needs ``asp_gym.core3d``)."""
        return self.facts(assembly).table(assembly, hold_budget)

    # ------------------------------------------------------------------ direct check
    def _samples_for(self, poses: tuple[PartPose, ...], a: int, k: int) -> np.ndarray | None:
        if (poses, a, k) not in self._samples:
            sc, where = self._full_scene(poses)
            sc.model.geom_conaffinity[sc.part_geoms[a] + [sc.holder_geoms[a]]] = 0
            self._variant_facts(sc, poses, a, k, where[(a, k)])
        return self._samples.get((poses, a, k))

    def check_direct(self, assembly, placed: Iterable[int], target: int, holders: Iterable[int] = ()) -> DirectCheck:
        """Check one placement in a freshly compiled scene of exactly the placed parts, the holders of the parts
        ``holders`` and the held part as compiled geoms, along the same motions (and transit samples)."""
        poses = poses_of(assembly)
        placed, holders, target = sorted(set(int(i) for i in placed)), sorted(set(int(h) for h in holders)), int(target)
        if target in placed:
            return DirectCheck(False, FailureReason.ALREADY_PLACED, (), (), ())
        nb, grounded = contact_facts(poses)
        supported = bool(grounded[target]) or any((int(nb[target]) >> j) & 1 for j in placed)
        n = len(poses)
        free, blockers, held_by, any_reach = [], set(), set(), False
        for k, g in enumerate(self.variants(poses[target])):
            st = self._solve(poses[target])[k]
            if not st.ok:
                continue
            held = held_boxes_tool(poses[target], g, self.shrink_mm)
            sc = build_scene3d(self.robot, self._mjspec, poses, present=placed, holders=holders,
                               shrink_mm=self.shrink_mm, margin_m=self.margin_m, held_sets=[held])
            set_held(sc, 0)
            reached, touched = self._run_straight(sc, st)
            samples = self._samples_for(poses, target, k) if reached else None
            if reached and samples is not None:
                reached, more = self._run_samples(sc, st, samples)
                touched |= more
            if not reached:
                continue
            any_reach = True
            blockers |= {o for o in touched if o < n}
            held_by |= {o - n for o in touched if o >= n}
            if not touched:
                free.append(k)
        reason = (FailureReason.UNREACHABLE if not any_reach else FailureReason.UNSUPPORTED if not supported
                  else None if free else
                  FailureReason.BLOCKED if blockers else getattr(FailureReason, "HOLDER_BLOCKS", FailureReason.BLOCKED))
        return DirectCheck(reason is None, reason, tuple(free), tuple(sorted(blockers)), tuple(sorted(held_by)))

    # ------------------------------------------------------------------ for pictures
    def motion(self, assembly, part: int, k: int, transit_steps: int = 30) -> Motion3D:
        """The joint path of grasp ``k`` of ``part``: transit (``transit_steps`` poses), approach, release,
        retreat."""
        st = self._solve(poses_of(assembly)[int(part)])[int(k)]
        s = np.linspace(0.0, 1.0, transit_steps, endpoint=False)
        q = [self.home_q + s[:, None] * (st.q[0] - self.home_q), st.q, np.repeat(st.q[-1:], len(st.release), 0),
             st.q[-2::-1]]
        f = [np.full(transit_steps + len(st.q), st.hold), np.array(st.release),
             np.full(len(st.q) - 1, st.release[-1])]
        held = np.r_[np.ones(transit_steps + len(st.q), bool), np.zeros(len(st.release) + len(st.q) - 1, bool)]
        phase = (("transit",) * transit_steps + ("approach",) * len(st.q) + ("release",) * len(st.release)
                 + ("retreat",) * (len(st.q) - 1))
        return Motion3D(np.concatenate(q), np.concatenate(f), held, phase)

    def final_configuration(self, assembly, part: int, k: int) -> np.ndarray:
        """Arm joints (7,) + finger joints (2,) at the target pose of grasp ``k`` of ``part``."""
        st = self._solve(poses_of(assembly)[int(part)])[int(k)]
        return np.concatenate([st.q[-1], [st.hold, st.hold]])
