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
and holders are shrunk by ``shrink_mm``; the robot's margins are switched off there, so MuJoCo computes no
near-miss contacts). Along the transit, a joint-space line from the home pose
(:data:`~asp_gym.sim.motion3d.HOME_3D_DEG`) to the pre-place pose, the samples are chosen by conservative
advancement (:func:`~asp_gym.sim.transit3d.advance`): from a sample where every not-yet-touched pair (an obstacle,
the table or two non-adjacent links) is at least its MuJoCo contact distance ``d`` apart (distances within the
margin ``margin_mm``; pairs without a contact are at least ``margin_mm`` apart), the next sample is as far as no
point can close any gap in between: self pairs at the rate of the joints between the two links times the
straight-arm reach ``R`` (:meth:`FramesChecker._link_reach`), obstacle and table pairs at the speed bound of the
robot's and the held part's geoms at the sample plus its growth along the line (:mod:`asp_gym.sim.transit3d`). So no
contact is missed; a pair within ``touch_mm`` at a sample counts as touching (conservative by at most
``touch_mm``). The samples are computed once per (assembly, part, grasp) with
every obstacle present and reused by :meth:`FramesChecker.check_direct`, so the direct check (a scene with only
the placed parts and the given holders) sees every pair at the same poses: it agrees with the table's pairwise
facts exactly (``tests/asp_gym/sim/test_checker3d.py``).

Cost (2-core machine shared by several jobs, CPU time, generated frames, checker reused): a transit takes ~60
samples on average at 7 parts (~116 with the straight-arm bound for every pair, before session 9's helper 8), each
one MuJoCo kinematics and collision call (about 2,600 per 7-part table with the straight poses). An obstacle touched
along a transit is switched off for its rest (:class:`~asp_gym.sim.transit3d.Probe`): its contacts no longer limit
a step, so the samples and facts stay the same while the collision calls get 27% cheaper. Split of a 7-part table's
CPU time (session 12, 30 frames, load ~1, 97 ms in all): MuJoCo's kinematics and collision calls 36 ms (~27 contacts
per transit sample within the margin); the speed bound 12 ms (~650 :meth:`~asp_gym.sim.transit3d.LinkBounds.rate_now`
calls of ~15 us); the rest of the advancement ~10 us per sample, about a dozen numpy calls whose overhead, not their
arithmetic, is the cost; IK and scene building ~10 ms. A table (IK and stability facts included):
``benchmarks/frames3d_speed.py``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from asp_gym.core import FailureReason
from asp_gym.sim.facts3d import DirectCheck, FramesFacts, Motion3D, contact_facts, poses_of, support_facts3d
from asp_gym.sim.ik import TopDownIK
from asp_gym.sim.motion3d import (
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
from asp_gym.sim.transit3d import Probe, advance, run_samples

__all__ = ["FramesChecker", "FramesFacts", "DirectCheck", "Motion3D", "poses_of", "contact_facts"]

_EMPTY_I, _EMPTY_F = np.zeros(0, dtype=np.int64), np.zeros(0)
_min = np.minimum.reduce


@lru_cache(maxsize=4096)
def _grasps(pose: PartPose, max_opening_mm: float) -> tuple[Grasp3D, ...]:
    return grasps_for(pose, max_opening_mm)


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
    """

    def __init__(self, robot: RobotSpec | str | None = None, shrink_mm: float = 0.5, margin_mm: float = 60.0,
                 touch_mm: float = 1.0, home_deg: Sequence[float] = HOME_3D_DEG) -> None:
        self.robot = get_robot(robot)
        self.shrink_mm, self.margin_m, self.touch_m = float(shrink_mm), margin_mm / 1000.0, touch_mm / 1000.0
        self.ik = TopDownIK(self.robot, refine=False)
        self._pos_tol2, self._cos_tol = self.ik.pos_tol_m**2, np.cos(self.ik.rot_tol_rad)  # tool pose checks
        self.home_q = np.radians(np.asarray(home_deg, dtype=np.float64))
        if self.home_q.shape != (7,) or not self.ik.kinematics.within_limits(self.home_q[None])[0]:
            raise ValueError(f"home_deg must be 7 joint angles within the limits, got {tuple(home_deg)}")
        self._mjspec = robot_spec_3d(self.robot, self.margin_m)
        self._R, self._R_tcp = self._link_reach()
        self._straight: dict[PartPose, list[_Straight]] = {}
        self._samples: dict[tuple, np.ndarray] = {}

    def _link_reach(self) -> tuple[np.ndarray, np.ndarray]:
        """``R`` (8, 7): ``R[c, j - 1]`` bounds the distance from joint ``j``'s axis of any point of links
        ``j .. c`` (gripper and fingers count as link 7); and ``tcp`` (7,): the tcp's bound [m].

        Measured in the straight zero pose with the fingers wide open, from a pivot that stays on axis ``j``
        (joints 1-2: the shoulder, 3-4: the elbow, 5-6: the wrist centre, 7: the tcp): two points of the arm are
        never farther apart than along the straight arm, and a geom's bounding sphere covers its points. Joint 7
        turns only the rigid hand: its row uses the distance from the axis itself (its distance from the tcp, the
        pivot of the transit's growth bound, is kept as ``_hand_from_tcp``)."""
        sc = build_scene3d(self.robot, self._mjspec, (), present=(), holders=(), shrink_mm=self.shrink_mm,
                           margin_m=self.margin_m)
        m, d = sc.model, sc.data
        d.qpos[:] = 0.0
        d.qpos[sc.finger_qpos] = self.robot.gripper_max_opening_mm / 2000.0
        mujoco.mj_kinematics(m, d)
        ids = [m.joint(ROBOT_PREFIX + j).id for j in self.robot.arm_joints]
        tcp = d.site_xpos[sc.tcp_site].copy()
        pivots = [d.xanchor[ids[i]].copy() for i in (1, 1, 3, 3, 5, 5)] + [tcp]
        geoms = [g for g in range(m.ngeom) if sc.chain[g] >= 2 and m.geom_contype[g] == 3]
        R = np.zeros((8, 7))
        for c in range(2, 8):
            for jj in range(1, c + 1):
                reach = [np.linalg.norm(d.geom_xpos[g] - pivots[jj - 1]) + m.geom_rbound[g] for g in geoms
                         if max(jj, 2) <= sc.chain[g] <= c]
                R[c, jj - 1] = max(reach, default=0.0)
        # joint 7 turns only the rigid hand about its own axis: distances from that axis, not from a pivot
        axis = d.xaxis[ids[6]]
        rel = [d.geom_xpos[g] - tcp for g in geoms if sc.chain[g] == 7]
        hand = [g for g in geoms if sc.chain[g] == 7]
        R[7, 6] = max(np.linalg.norm(r - (r @ axis) * axis) + m.geom_rbound[g] for r, g in zip(rel, hand, strict=True))
        self._hand_from_tcp = max(float(np.linalg.norm(r)) + m.geom_rbound[g] for r, g in zip(rel, hand, strict=True))
        return R, np.array([np.linalg.norm(tcp - p) for p in pivots])

    def variants(self, part) -> tuple[Grasp3D, ...]:
        """The grasps of a part (``Part3D`` or :class:`PartPose`)."""
        pose = part if isinstance(part, PartPose) else PartPose.of(part)
        return _grasps(pose, float(self.robot.gripper_max_opening_mm))

    # ------------------------------------------------------------------ IK of the straight poses
    def _solve(self, pose: PartPose) -> list[_Straight]:
        """The straight poses of every grasp of a part, solved once per pose (cached)."""
        done = self._straight.get(pose)
        if done is not None:
            return done
        grasps = self.variants(pose)
        if not grasps:
            self._straight[pose] = []
            return []
        tr = [straight_targets(pose, g) for g in grasps]
        res = self.ik.solve_oriented_paths(np.stack([t for t, _ in tr]), np.stack([R for _, R in tr]))
        out = []
        for i, g in enumerate(grasps):
            hold, rel = finger_openings_m(pose, g)
            reach = max(float(np.linalg.norm(np.abs(c) + h)) for c, h in held_boxes_tool(pose, g, 0.0))
            out.append(_Straight(res.q[i], bool(res.ok[i].all()), tr[i][0], tr[i][1], hold, rel, reach))
        self._straight[pose] = out
        return out

    # ------------------------------------------------------------------ contacts at one pose
    def _contacts(self, sc: Scene3D, row: np.ndarray, fingers: float,
                  limit: float) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray]:
        """Set the pose and collide: ``(terminal, owners3, dists, classes)``: ``terminal`` when the table or a self
        pair is within ``limit``; per contact its obstacle owner + 3 (parts ``i``, holders ``N + h``; 0 = table or
        self, :attr:`Scene3D.pair_owner3`), its distance [m] and its pair class (:attr:`Scene3D.pair_class`)."""
        m, d = sc.model, sc.data
        qpos = d.qpos
        qpos[sc.arm_index] = row
        qpos[sc.finger_index] = fingers
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        if not d.ncon:
            return False, _EMPTY_I, _EMPTY_F, _EMPTY_I
        con = d.contact
        key = con.geom @ sc.pair_key
        dist = con.dist
        own3 = sc.pair_owner3_flat[key]
        return bool(dist[own3 == 0].min(initial=np.inf) < limit), own3, dist, sc.pair_class_flat[key]

    def _tool_ok(self, sc: Scene3D, target: np.ndarray, R: np.ndarray) -> bool:
        d = sc.data
        if ((d.site_xpos[sc.tcp_site] - target) ** 2).sum() > self._pos_tol2:
            return False
        cos = ((R.T @ d.site_xmat[sc.tcp_site].reshape(3, 3)).trace() - 1.0) / 2.0
        return cos >= self._cos_tol

    def _run_straight(self, sc: Scene3D, st: _Straight) -> tuple[bool, set[int]]:
        """Approach (holding), release, retreat: ``(reached, touched owners)``."""
        touched: set[int] = set()
        enable_held(sc, True)
        sc.model.geom_margin[sc.margin_geoms] = 0.0  # penetrations only: no margin contacts to compute
        try:
            return self._straight_steps(sc, st, touched)
        finally:
            sc.model.geom_margin[sc.margin_geoms] = self.margin_m

    def _straight_steps(self, sc: Scene3D, st: _Straight, touched: set[int]) -> tuple[bool, set[int]]:
        probe, own3_of = Probe(sc, st.hold), sc.pair_owner3_flat
        hits = []
        steps = [(i, st.hold, True) for i in range(len(st.q))]
        steps += [(len(st.q) - 1, f, False) for f in st.release]
        steps += [(i, st.release[-1], False) for i in range(len(st.q) - 2, -1, -1)]
        fingers, held = st.hold, True
        for i, f, holding in steps:
            if held and not holding:  # released: the held part is gone from here on
                enable_held(sc, False)
                held = False
            if f != fingers:
                probe.set_fingers(f)
                fingers = f
            hit = probe.at(st.q[i])
            # release and retreat repeat the approach's arm poses: their tool poses were checked there
            if holding and not self._tool_ok(sc, st.targets[i], st.R):
                return False, set()
            if hit is not None:
                key, dist = hit
                if _min(dist) < 0.0:  # some pair penetrates
                    own3 = own3_of.take(key)[dist < 0.0]
                    if not own3.all():  # the table or a self pair (owner 0)
                        return False, set()
                    hits.append(own3)
        if hits:
            touched.update((np.unique(np.concatenate(hits)) - 3).tolist())
        return True, touched

    def _transit(self, sc: Scene3D, st: _Straight) -> tuple[np.ndarray, np.ndarray, Callable]:
        """The transit's start, displacement and contact function (holding the part)."""
        enable_held(sc, True)
        return self.home_q, st.q[0] - self.home_q, lambda q: self._contacts(sc, q, st.hold, self.touch_m)

    def _advance(self, sc: Scene3D, st: _Straight) -> tuple[np.ndarray, bool, set[int]]:
        """Conservative advancement along the transit (:func:`~asp_gym.sim.transit3d.advance`)."""
        enable_held(sc, True)
        q0, dq = self.home_q, st.q[0] - self.home_q
        R = self._R.copy()
        R[7] = np.maximum(R[7], self._R_tcp + st.held_reach)
        P = R.copy()  # from the pivots: the same but for joint 7, whose pivot is the tcp
        P[7, 6] = max(self._hand_from_tcp, st.held_reach)
        return advance(Probe(sc, st.hold), sc, q0, dq, R, P, self.margin_m, self.touch_m)

    def _run_samples(self, sc: Scene3D, st: _Straight, samples: np.ndarray) -> tuple[bool, set[int]]:
        q0, dq, contacts = self._transit(sc, st)
        return run_samples(contacts, q0, dq, samples, self.touch_m)

    # ------------------------------------------------------------------ the facts
    def _full_scene(self, poses: tuple[PartPose, ...]) -> tuple[Scene3D, dict[tuple[int, int], int]]:
        """Every part and holder, and one held set per (part, grasp) whose IK succeeded (shared by equal boxes):
        the scene and the held-set index of those (part, grasp)."""
        n = len(poses)
        sets, index, where = [], {}, {}
        for a in range(n):
            solved = self._solve(poses[a])
            for k, g in enumerate(self.variants(poses[a])):
                if not solved[k].ok:  # never run: no held set
                    continue
                boxes = held_boxes_tool(poses[a], g, self.shrink_mm)
                key = tuple(np.round(np.concatenate([x for box in boxes for x in box]), 9).tolist())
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
                reachable[a, k], touched = self._variant_facts(sc, poses, a, k, where.get((a, k), -1))
                for o in touched:
                    if o < n:
                        blocked[a, k] |= 1 << o
                    else:
                        holder[a, k] |= 1 << (o - n)
            m.geom_conaffinity[own] = 1
        nb, grounded = support_facts3d(assembly, poses)
        return FramesFacts(reachable, blocked, holder, nb, grounded, names)

    def table(self, assembly, hold_budget: int = 1):
        """The ``FramesValidityTable`` of an ``Assembly3D`` (needs ``asp_gym.core3d``)."""
        return self.facts(assembly).table(assembly, hold_budget)

    # ------------------------------------------------------------------ direct check
    def _samples_for(self, poses: tuple[PartPose, ...], a: int, k: int) -> np.ndarray | None:
        if (poses, a, k) not in self._samples:
            sc, where = self._full_scene(poses)
            sc.model.geom_conaffinity[sc.part_geoms[a] + [sc.holder_geoms[a]]] = 0
            self._variant_facts(sc, poses, a, k, where.get((a, k), -1))
        return self._samples.get((poses, a, k))

    def check_direct(self, assembly, placed: Iterable[int], target: int, holders: Iterable[int] = ()) -> DirectCheck:
        """Check one placement in a freshly compiled scene of exactly the placed parts, the holders of the parts
        ``holders`` and the held part as compiled geoms, along the same motions (and transit samples)."""
        poses = poses_of(assembly)
        target = int(target)
        placed = sorted(set(int(i) for i in placed))
        holders = sorted(set(int(h) for h in holders) - {target})  # a part is never held while it is placed
        if target in placed:
            return DirectCheck(False, FailureReason.ALREADY_PLACED, (), (), ())
        nb, grounded = support_facts3d(assembly, poses)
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
