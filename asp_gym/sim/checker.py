"""MuJoCo placement checks: the cached validity table and the direct check it must equal.

:meth:`PlacementChecker.table` computes, once per assembly, for every part ``a`` and grasp variant ``k``:

1. the IK trajectory of the descent (:class:`~asp_gym.sim.ik.TopDownIK`); the variant is *unreachable*
   if any pose fails (joint limits, tolerance) or the robot touches the table anywhere along it;
2. the *blocked-by* set: with every other part present, the parts that any robot geom or the held part
   touches at any descent pose (contacts attributed to parts by geom id).

:meth:`PlacementChecker.check_direct` instead builds a scene holding only the placed parts of a state and
the one held part, and runs the same descents looking for any contact. The two agree on every state
(``tests/sim/test_checker.py`` checks random states) because each trajectory is fixed per (part,
variant) and contacts are pairwise.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np

from asp_gym.assembly import ROBOT_KEEPOUT_RADIUS_MM, Assembly, Part, keepout_violation
from asp_gym.core import FailureReason, ValidityTable, parts_from_state, support_facts
from asp_gym.parts import FLAT_PART_TYPES, PartType
from asp_gym.sim.grasps import (
    DESCENT_OFFSETS_MM,
    MAX_VARIANTS,
    GraspVariant,
    finger_opening_m,
    grasp_point,
    grasp_variants,
)
from asp_gym.sim.ik import TopDownIK
from asp_gym.sim.robot import RobotSpec, get_robot
from asp_gym.sim.scene import SceneModel, SlotScene, build_scene, build_slot_scene, held_key, scene_template

__all__ = ["PlacementChecker", "DirectCheck", "build_validity_table"]


@dataclass(frozen=True)
class DirectCheck:
    """Result of a direct check of one placement.

    :param valid: the placement is valid.
    :param reason: why not (None when valid).
    :param free_variants: indices of grasp variants that are reachable and collision-free.
    :param blocking_parts: placed parts touched by some reachable variant.
    """

    valid: bool
    reason: FailureReason | None
    free_variants: tuple[int, ...]
    blocking_parts: tuple[int, ...]


class PlacementChecker:
    """Runs the robot's IK and collision checks for assemblies.

    :param robot: robot spec or registered name (default ``"iiwa7"``).
    :param shrink_mm: geometry shrink that tolerates touching at the final pose [mm].
    :param descent_mm: heights of the checked descent poses above the target [mm].
    :param ik_cache_size: number of (part pose, variant) IK trajectories kept.
    :param refine_ik: refine closed-form IK failures by damped least squares with joint 3 free (slower;
        default False: joint 3 = 0 everywhere).
    """

    def __init__(
        self,
        robot: RobotSpec | str | None = None,
        shrink_mm: float = 0.5,
        descent_mm: tuple[float, ...] = DESCENT_OFFSETS_MM,
        ik_cache_size: int = 100_000,
        refine_ik: bool = False,
    ) -> None:
        self.robot = get_robot(robot)
        self.shrink_mm = float(shrink_mm)
        self.descent_mm = tuple(float(h) for h in descent_mm)
        # Joint 3 stays at 0 (closed form, no DLS refinement): yaw gaps of the closed form are covered by
        # the 180-degree grasp variants, and every trajectory stays a deterministic function of its pose.
        self.ik = TopDownIK(self.robot, refine=refine_ik)
        self._variants = {t: grasp_variants(t, self.robot.gripper_max_opening_mm) for t in FLAT_PART_TYPES}
        self._descent_offsets = np.array([[0.0, 0.0, h / 1000.0] for h in self.descent_mm])
        self._mjspec = self.robot.load_spec()
        self._template = scene_template(self.robot, shrink_mm=self.shrink_mm, robot_mjspec=self._mjspec)
        self._slot_scenes: dict[tuple[int, ...], SlotScene] = {}
        self._ik_cache: OrderedDict[tuple, tuple[np.ndarray, bool]] = OrderedDict()
        self._ik_cache_size = int(ik_cache_size)

    def variants(self, ptype: PartType) -> tuple[GraspVariant, ...]:
        """The grasp variants of a part type for this robot's gripper."""
        return self._variants[ptype]

    # ------------------------------------------------------------------ IK
    def trajectory(self, part: Part, k: int) -> tuple[np.ndarray, bool]:
        """Joint trajectory (P, 7) of variant ``k`` of ``part`` and whether the closed-form IK solved
        every pose within joint limits (the tool pose is verified by :meth:`_run_descent`)."""
        q, ok, _, _ = self._path(part, k)
        return q, ok

    def solve_trajectories(self, items: Iterable[tuple[Part, int]]) -> None:
        """Solve the descents of many (part, variant) pairs in one batched IK call (cached).

        The closed form is checked here for reach and joint limits only; the tool pose it gives is
        verified with MuJoCo kinematics at every pose of every descent that the checker runs
        (:meth:`_run_descent`), so a solution off by more than the IK tolerance never counts as reached.
        """
        todo, keys = [], []
        for part, k in items:
            key = (int(part.type), part.x_mm, part.y_mm, part.yaw_deg, k)
            if key in self._ik_cache:
                self._ik_cache.move_to_end(key)
            elif key not in keys:
                todo.append((part, k))
                keys.append(key)
        if not todo:
            return
        starts, yaws = zip(*(grasp_point(p, self.variants(p.type)[k]) for p, k in todo), strict=True)
        targets = np.asarray(starts)[:, None, :] + self._descent_offsets[None, :, :]
        yaws = np.array(yaws)
        res = self.ik.solve_descent(targets, yaws, verify=False)
        for i, key in enumerate(keys):
            self._ik_cache[key] = (np.asarray(res.q[i], dtype=np.float64), bool(np.all(res.ok[i])),
                                   targets[i], float(yaws[i]))
        while len(self._ik_cache) > self._ik_cache_size:
            self._ik_cache.popitem(last=False)

    def _path(self, part: Part, k: int) -> tuple[np.ndarray, bool, np.ndarray, float]:
        self.solve_trajectories([(part, k)])
        return self._ik_cache[(int(part.type), part.x_mm, part.y_mm, part.yaw_deg, k)]

    def final_configuration(self, assembly: Assembly, part: int, k: int) -> np.ndarray:
        """Arm joints (7,) + finger joints (2,) at the target pose of variant ``k`` of ``part``."""
        p = assembly.parts[part]
        q, _ = self.trajectory(p, k)
        f = finger_opening_m(p.type, self.variants(p.type)[k])
        return np.concatenate([q[-1], [f, f]])

    # ------------------------------------------------------------------ contacts
    def _run_descent(self, scene: SceneModel, part: Part, k: int) -> tuple[bool, int]:
        """Run the descent of variant ``k`` of ``part`` in ``scene``.

        At every pose: MuJoCo kinematics, a check that the tcp is within the IK tolerance of the target
        pose, and collision detection. Returns ``(reached, touched)``: ``reached`` is False when IK failed,
        the tool pose is off, or the robot touches the table (the rest of the descent is then skipped);
        ``touched`` is the bitmask of parts the robot or the held part touches.
        """
        q, ok, targets, yaw = self._path(part, k)
        if not ok:
            return False, 0
        m, d = scene.model, scene.data
        finger = finger_opening_m(part.type, self.variants(part.type)[k])
        rows = np.zeros((q.shape[0], m.nq))
        rows[:, scene.arm_qpos] = q
        rows[:, scene.finger_qpos] = finger
        c, s = math.cos(yaw), math.sin(yaw)
        owner = scene.geom_owner
        pos_tol2, cos_tol = self.ik.pos_tol_m**2, math.cos(self.ik.rot_tol_rad)
        qpos, xpos, xmat = d.qpos, d.site_xpos[scene.tcp_site], d.site_xmat[scene.tcp_site]  # live views
        touched = 0
        for row, (tx, ty, tz) in zip(rows, targets.tolist(), strict=True):
            qpos[:] = row
            mujoco.mj_kinematics(m, d)
            px, py, pz = xpos.tolist()
            if (px - tx) ** 2 + (py - ty) ** 2 + (pz - tz) ** 2 > pos_tol2:
                return False, 0
            # rotation angle between R and the top-down target R* (columns x*, y*, z*):
            # trace(R*^T R) = 1 + 2 cos(angle)
            r = xmat.tolist()
            if (c * r[0] + s * r[3] + s * r[1] - c * r[4] - r[8] - 1.0) / 2.0 < cos_tol:
                return False, 0
            mujoco.mj_collision(m, d)
            n = d.ncon
            if n:
                g = d.contact.geom[:n]
                o1, o2 = owner[g[:, 0]], owner[g[:, 1]]
                o = np.where(o1 != -1, o1, o2)
                if (o == -2).any():
                    return False, 0
                for i in set(o.tolist()):
                    touched |= 1 << i
        return True, touched

    def _slot_scene(self, assembly: Assembly) -> SceneModel:
        """A compiled scene with enough part slots (capacities rounded up to even numbers per part type,
        one compiled model kept per capacity), loaded with ``assembly``."""
        counts = [sum(p.type == t for p in assembly.parts) for t in FLAT_PART_TYPES]
        capacity = tuple(2 * ((c + 1) // 2) for c in counts)
        slots = self._slot_scenes.get(capacity)
        if slots is None:
            slots = build_slot_scene(self._template, dict(zip(FLAT_PART_TYPES, capacity, strict=True)))
            self._slot_scenes[capacity] = slots
        slots.load(assembly)
        return slots.scene

    # ------------------------------------------------------------------ cached table
    def check_keepout(self, assembly: Assembly) -> None:
        """Refuse an assembly that enters this robot's base keep-out zone. Assemblies are checked against
        every registered robot's base when they are built; this covers a base moved with
        :meth:`~asp_gym.sim.robot.RobotSpec.with_base`.

        :raises InvalidAssemblyError: naming the part (canonical numbering) and the base.
        """
        from asp_gym.errors import InvalidAssemblyError

        base = (1000.0 * self.robot.base_pos_m[0], 1000.0 * self.robot.base_pos_m[1])
        for i, p in enumerate(assembly.parts):
            if keepout_violation(p.footprint_mm, [base]) is not None:
                raise InvalidAssemblyError(
                    f"part {i} (canonical numbering): footprint comes within {ROBOT_KEEPOUT_RADIUS_MM:.0f} mm of "
                    f"the base of robot {self.robot.name!r} at ({base[0]:.0f}, {base[1]:.0f}) mm")

    def table(self, assembly: Assembly, parts: Iterable[int] | None = None) -> ValidityTable:
        """The validity table of ``assembly`` (rows only for ``parts`` if given; others unreachable)."""
        self.check_keepout(assembly)
        n = assembly.num_parts
        rows = range(n) if parts is None else sorted(set(int(i) for i in parts))
        reachable = np.zeros((n, MAX_VARIANTS), dtype=bool)
        blocked = np.zeros((n, MAX_VARIANTS), dtype=np.int64)
        self.solve_trajectories(
            (assembly.parts[a], k) for a in rows for k in range(len(self.variants(assembly.parts[a].type)))
        )
        scene = self._slot_scene(assembly)
        m = scene.model
        for a in rows:
            part = assembly.parts[a]
            own = scene.part_geoms[a]
            m.geom_conaffinity[own] = 0
            for k, v in enumerate(self.variants(part.type)):
                hg = scene.held_geoms[held_key(part.type, v)]
                m.geom_contype[hg] = 1
                reachable[a, k], blocked[a, k] = self._run_descent(scene, part, k)
                m.geom_contype[hg] = 0
            m.geom_conaffinity[own] = 1
        neighbours, first = support_facts(assembly)
        names = tuple(tuple(v.name for v in self.variants(p.type)) for p in assembly.parts)
        return ValidityTable(reachable, blocked, neighbours, first, names)

    # ------------------------------------------------------------------ direct check
    def check_direct(self, assembly: Assembly, placed: Iterable[int], target: int) -> DirectCheck:
        """Check one placement by building the scene of exactly the placed parts and running every descent."""
        placed = sorted(set(int(i) for i in placed))
        target = int(target)
        if target in placed:
            return DirectCheck(False, FailureReason.ALREADY_PLACED, (), ())
        part = assembly.parts[target]
        touching = assembly.touching
        supported = (part.type != PartType.ANGLE_BRACKET) if not placed else any(touching[target, j] for j in placed)
        free, blockers, any_reach = [], set(), False
        for k, v in enumerate(self.variants(part.type)):
            if not self.trajectory(part, k)[1]:
                continue
            # A fresh scene with exactly the placed parts and this one held part (always colliding).
            template = scene_template(self.robot, held=[(part.type, v)], held_enabled=True,
                                      shrink_mm=self.shrink_mm, robot_mjspec=self._mjspec)
            scene = build_scene(template, assembly, parts=placed)
            reached, touched = self._run_descent(scene, part, k)
            if not reached:
                continue
            any_reach = True
            if touched:
                blockers |= set(parts_from_state(touched))
            else:
                free.append(k)
        if not any_reach:
            reason = FailureReason.UNREACHABLE
        elif not supported:
            reason = FailureReason.UNSUPPORTED
        elif not free:
            reason = FailureReason.BLOCKED
        else:
            reason = None
        return DirectCheck(reason is None, reason, tuple(free), tuple(sorted(blockers)))

    def is_valid_direct(self, assembly: Assembly, placed: Iterable[int], target: int) -> bool:
        return self.check_direct(assembly, placed, target).valid


def build_validity_table(assembly: Assembly, robot: RobotSpec | str | None = None) -> ValidityTable:
    """Convenience: the validity table of ``assembly`` for ``robot`` (builds a fresh checker; reuse a
    :class:`PlacementChecker` when labelling many assemblies)."""
    return PlacementChecker(robot).table(assembly)
