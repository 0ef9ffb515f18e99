"""Top-down inverse kinematics of the tool site, closed form for the LBR family, verified by MuJoCo.

Tool convention (every shipped robot, see ``assets/kuka_iiwa7/README.md``): the site ``tcp`` lies midway
between the finger pads' inner faces, at the pads' vertical centre, 0.162 m from the flange along the
approach axis. Its z axis is the approach direction (flange -> fingertips), its y axis the closing
direction (fingers at +y / -y), x = y x z. A *top-down* target with yaw ``psi`` asks for

    tcp z = (0, 0, -1),    tcp x = (cos psi, sin psi, 0),    tcp y = (sin psi, -cos psi, 0)    (world).

For a parallel gripper ``psi`` and ``psi + pi`` grasp the same way; the two are different IK problems.

Method. For a robot with :attr:`RobotSpec.lbr_lengths_m` (spherical shoulder and wrist, axes z y z -y z
y z) the 7-DoF redundancy is resolved by fixing **joint3 = 0**; the remaining 6-DoF arm has a closed
form: wrist centre = target + (d_wf + tool length) * (0, 0, 1), joint1 points the arm plane at it,
joint2/joint4 solve the shoulder-elbow-wrist triangle, joints 5/6/7 are the z-y-z Euler angles of the
remaining wrist rotation. That gives 8 joint-space branches (elbow up/down x two joint symmetries
of the LBR, see :data:`~asp_gym.sim.lbr_closed_form.BRANCHES`); for each target the first branch, in that fixed preference order,
that reaches and respects the joint limits is taken, so neighbouring targets get the same branch where
they can. Every returned solution is then checked with MuJoCo forward kinematics (``mj_kinematics`` on
the compiled robot-only model; ``site_xpos`` / ``site_xmat``): the reported errors are MuJoCo's, not
this module's. Targets where the closed form is not within tolerance (or every target, for a robot
without ``lbr_lengths_m``) are refined by damped least squares with ``mj_jacSite`` (all 7 joints,
joint limits enforced by clamping with a small active set); targets out of reach for any joint3
(wrist centre beyond the stretched arm or closer than joint4's limit allows) are not refined.

Reach (base at the origin on a table at z = 0, top-down tcp at z = 0.012 m; measured on a 2.5 mm
radius grid; ``test_reach_band_iiwa7`` / ``test_out_of_reach`` check it):

* iiwa7, yaw 0 on the +x axis: horizontal distance 0.400 .. 0.7975 m. The inner bound is joint4's
  120 deg limit (|shoulder-wrist| >= 0.40 m), the outer one the stretched arm (0.80 m); 0.30 m, 1.0 m and
  1.5 m are out of reach.
* iiwa7, every azimuth (5 deg grid) and every yaw (10 deg grid): 0.400 .. 0.795 m. The closed form
  alone (joint3 = 0) leaves gaps where joint1 (+-170 deg) and joint7 (+-175 deg) bite together: yaw
  within ~5 deg of azimuth + 180 deg for targets within ~10 deg of the base's +x axis, and yaw within ~5
  deg of the azimuth for targets behind the base; DLS (joint3 free) fills them.
* iiwa14: 0.4075 .. 0.8175 m (yaw 0), 0.4075 .. 0.8125 m (all yaws).

Cost (2-core machine shared with other jobs, best of 7 runs): :meth:`TopDownIK.solve` on 500 targets
~2.3 ms (~4.5 us per target: closed form vectorised over targets x 8 branches ~1 ms, one MuJoCo FK per
target ~1.1 ms); a single-target call ~160 us (numpy call overhead); :meth:`TopDownIK.solve_descent`
~270 us for one 16-pose path, ~2.5 ms for a batch of 32 paths x 16 poses (~5 us per pose) -- batch
where possible. A DLS iteration costs ~30-60 us; refined targets take ~5-15 iterations.

Files: :mod:`asp_gym.sim.arm_kinematics` (the robot-only model, FK, Jacobian, limits),
:mod:`asp_gym.sim.lbr_closed_form` (the 8 branches), :mod:`asp_gym.sim.dls` (the refinement and its seed),
:mod:`asp_gym.sim.rotations`; this module picks branches and refines, per target and per path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from asp_gym.sim.arm_kinematics import ArmKinematics
from asp_gym.sim.dls import dls_solve, generic_seed
from asp_gym.sim.lbr_closed_form import BRANCHES, LBRClosedForm
from asp_gym.sim.robot import RobotSpec, get_robot
from asp_gym.sim.rotations import rotation_angle, topdown_rotation

__all__ = ["IKResult", "TopDownIK"]


@dataclass
class IKResult:
    """Solutions for a batch of targets; leading shape ``(...)`` = the targets' batch shape.

    :param q: arm joint angles ``(..., 7)`` [rad] (best effort, within limits, where ``ok`` is False).
    :param ok: ``(...)`` bool: within joint limits and within both tolerances.
    :param pos_err_m: ``(...)`` tcp position error measured by MuJoCo FK [m].
    :param rot_err_rad: ``(...)`` tcp orientation error (angle of the relative rotation) by MuJoCo FK [rad].
    :param branch: ``(...)`` int: index into :data:`~asp_gym.sim.lbr_closed_form.BRANCHES` of the
        closed-form branch used, -1 if the solution came from (or was changed by) damped least squares.
    """

    q: np.ndarray
    ok: np.ndarray
    pos_err_m: np.ndarray
    rot_err_rad: np.ndarray
    branch: np.ndarray

    def reshaped(self, shape: tuple[int, ...]) -> IKResult:
        """The same solutions with leading shape ``shape``."""
        return IKResult(q=self.q.reshape(shape + (7,)), ok=self.ok.reshape(shape),
                        pos_err_m=self.pos_err_m.reshape(shape), rot_err_rad=self.rot_err_rad.reshape(shape),
                        branch=self.branch.reshape(shape))


class TopDownIK:
    """Top-down IK for one robot placed at its base pose (the method: the module docstring).

    The robot-only MuJoCo model is an :class:`~asp_gym.sim.arm_kinematics.ArmKinematics`.

    :param robot: a :class:`RobotSpec` or a registry name (``None``: ``"iiwa7"``).
    :param pos_tol_m: position tolerance for ``ok`` [m].
    :param rot_tol_rad: orientation tolerance for ``ok`` [rad] (1e-3 rad = 0.057 deg).
    :param refine: run damped least squares on targets the closed form does not solve.
    :param dls_max_iter: iterations per damped-least-squares solve.
    :param dls_damping: damping ``lambda`` of the least-squares step (units of the task error, m/rad).

    Attributes: ``robot``, ``kinematics`` (the :class:`~asp_gym.sim.arm_kinematics.ArmKinematics`) and, from
    it, ``model`` / ``data`` (robot-only model), ``joint_limits`` ``(7, 2)`` [rad], ``arm_qpos_adr``
    ``(7,)``, ``arm_dof_adr`` ``(7,)``, ``finger_qpos_adr`` ``(2,)`` (addresses in ``model``), ``site_id``
    (tool site in ``model``), ``home_q`` ``(7,)`` (the MJCF's ``home`` keyframe).
    """

    def __init__(
        self,
        robot: str | RobotSpec | None = None,
        *,
        pos_tol_m: float = 1e-4,
        rot_tol_rad: float = 1e-3,
        refine: bool = True,
        dls_max_iter: int = 50,
        dls_damping: float = 1e-3,
    ) -> None:
        self.robot = get_robot(robot)
        self.pos_tol_m = float(pos_tol_m)
        self.rot_tol_rad = float(rot_tol_rad)
        self.refine = bool(refine)
        self.dls_max_iter = int(dls_max_iter)
        self.dls_damping = float(dls_damping)
        self.kinematics = kin = ArmKinematics(self.robot)
        self._closed = LBRClosedForm.of(kin)
        self.model, self.data = kin.model, kin.data
        self.arm_qpos_adr, self.arm_dof_adr = kin.arm_qpos_adr, kin.arm_dof_adr
        self.finger_qpos_adr, self.joint_limits = kin.finger_qpos_adr, kin.joint_limits
        self.site_id, self.home_q = kin.site_id, kin.home_q

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo forward kinematics of the tool site (:meth:`ArmKinematics.fk
        <asp_gym.sim.arm_kinematics.ArmKinematics.fk>`): world positions ``(..., 3)`` [m] and rotations
        ``(..., 3, 3)`` of arm joint angles ``(..., 7)`` [rad]."""
        return self.kinematics.fk(q)

    def site_jacobian(self, q: np.ndarray) -> np.ndarray:
        """The tool site's ``(6, 7)`` Jacobian at ``q`` (rows: linear [m/rad], then angular [rad/rad],
        both in the world frame), from ``mj_jacSite`` -- the one the DLS refinement uses."""
        return self.kinematics.site_jacobian(q)

    # ------------------------------------------------------------------ shared steps
    def _closed_form(self, targets: np.ndarray, R_des: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """All 8 closed-form branches: q ``(N, 8, 7)`` and reach ``(N,)`` (needs ``lbr_lengths_m``)."""
        return self._closed.solve(targets, R_des)

    def _errors(self, q: np.ndarray, targets: np.ndarray, R_des: np.ndarray) -> tuple[np.ndarray, ...]:
        """(ok, pos_err, rot_err) of ``q`` ``(N, 7)`` by MuJoCo FK."""
        pos, mat = self.kinematics.fk(q)
        diff = pos - targets
        pos_err = np.sqrt((diff * diff).sum(axis=-1))
        rot_err = rotation_angle(mat, R_des)
        ok = self.kinematics.within_limits(q) & (pos_err <= self.pos_tol_m) & (rot_err <= self.rot_tol_rad)
        return ok, pos_err, rot_err

    def _dls(self, seed: np.ndarray, target: np.ndarray, R_des: np.ndarray) -> np.ndarray:
        return dls_solve(self.kinematics, seed, target, R_des, max_iter=self.dls_max_iter,
                         damping=self.dls_damping, pos_tol_m=self.pos_tol_m, rot_tol_rad=self.rot_tol_rad)

    def _try_dls(self, res: IKResult, i: int, seed: np.ndarray, targets: np.ndarray, R_des: np.ndarray) -> None:
        """Refine target ``i`` from ``seed``; keep the result in ``res`` (flat) if it is ok or closer."""
        qi = self._dls(seed, targets[i], R_des[i])
        oki, pe, re = self._errors(qi[None], targets[i : i + 1], R_des[i : i + 1])
        if oki[0] or pe[0] + re[0] < res.pos_err_m[i] + res.rot_err_rad[i]:
            res.q[i], res.ok[i], res.pos_err_m[i], res.rot_err_rad[i], res.branch[i] = qi, oki[0], pe[0], re[0], -1

    def _prepare(self, targets_m: np.ndarray, yaws_rad: np.ndarray) -> tuple[np.ndarray, ...]:
        targets = np.asarray(targets_m, dtype=np.float64)
        if targets.shape[-1:] != (3,):
            raise ValueError(f"targets_m must have shape (..., 3), got {targets.shape}")
        yaws = np.broadcast_to(np.asarray(yaws_rad, dtype=np.float64), targets.shape[:-1])
        return targets.reshape(-1, 3), yaws.reshape(-1), topdown_rotation(yaws.reshape(-1))

    # ------------------------------------------------------------------ independent targets
    def solve(self, targets_m: np.ndarray, yaws_rad: np.ndarray | float) -> IKResult:
        """Solve top-down IK for each target independently.

        :param targets_m: world tcp positions ``(P, 3)`` (any leading shape ``(..., 3)``) [m].
        :param yaws_rad: grasp yaws ``(P,)`` (broadcast against the targets' leading shape) [rad]:
            tcp x axis = (cos yaw, sin yaw, 0), tcp z axis = (0, 0, -1).
        :returns: an :class:`IKResult` with leading shape ``(P,)``.
        """
        shape = np.shape(targets_m)[:-1]
        targets, yaws, R_des = self._prepare(targets_m, yaws_rad)
        res, reach = self._first_valid_branch(targets, R_des)
        if self.refine:
            for i in np.flatnonzero(~res.ok & reach):
                # closed form: its (clamped, least-violating) branch first; then the generic seed
                seeds = [res.q[i]] if self._closed is not None else []
                if res.branch[i] < 0:
                    seeds.append(generic_seed(self.kinematics, targets[i], yaws[i]))
                for seed in seeds:
                    self._try_dls(res, i, seed, targets, R_des)
                    if res.ok[i]:
                        break
        return res.reshaped(shape)

    def _first_valid_branch(self, targets: np.ndarray, R_des: np.ndarray) -> tuple[IKResult, np.ndarray]:
        """Per target the first branch (in :data:`BRANCHES` order) that reaches within the joint limits, else
        the least-violating one, clipped (branch -1); without a closed form the home pose. Checked by FK."""
        n = targets.shape[0]
        if self._closed is not None:
            q_all, reach = self._closed.solve(targets, R_des)
            valid = reach[:, None] & self.kinematics.within_limits(q_all)
            has = valid.any(axis=1)
            branch = np.argmax(valid, axis=1)
            if not has.all():  # no valid branch: take the least-violating one (a DLS seed)
                branch[~has] = np.argmin(self.kinematics.limit_violation(q_all[~has]), axis=1)
            q = q_all[np.arange(n), branch]
            branch = np.where(has, branch, -1)
        else:
            reach = np.ones(n, dtype=bool)
            q = np.tile(self.home_q, (n, 1))
            branch = np.full(n, -1)
        q = np.clip(q, self.joint_limits[:, 0], self.joint_limits[:, 1])
        ok, pos_err, rot_err = self._errors(q, targets, R_des)
        return IKResult(q, ok, pos_err, rot_err, branch), reach

    # ------------------------------------------------------------------ paths
    def solve_descent(self, targets_m: np.ndarray, yaw_rad: float | np.ndarray, *, verify: bool = True) -> IKResult:
        """Solve a path of top-down poses with ONE branch for the whole path, so that ``q`` is continuous.

        The branch is the one (in :data:`BRANCHES` order) valid at the most poses. Poses it leaves
        unsolved are refined by DLS from their predecessor's solution (if ``refine``); a robot without a
        closed form is solved pose by pose, each seeded by the previous one.

        :param targets_m: world tcp positions ``(P, 3)`` along the path, in path order [m]; a batch of
            paths ``(N, P, 3)`` is solved at once.
        :param yaw_rad: the path's yaw [rad] (a float, or ``(N,)`` for a batch of paths).
        :param verify: check every solution with MuJoCo FK here. With ``False`` (for callers that run
            MuJoCo kinematics at every pose anyway and check the tool pose there, like
            :class:`asp_gym.sim.checker.PlacementChecker`), ``ok`` only says the closed form reached the
            pose within joint limits, the errors are NaN and nothing is refined.
        :returns: an :class:`IKResult` with leading shape ``(P,)`` (or ``(N, P)``); ``ok`` per pose.
        """
        t = np.asarray(targets_m, dtype=np.float64)
        single = t.ndim == 2
        if single:
            t = t[None]
        if t.ndim != 3 or t.shape[-1] != 3:
            raise ValueError(f"targets_m must have shape (P, 3) or (N, P, 3), got {np.shape(targets_m)}")
        N, P = t.shape[:2]
        yaws = np.broadcast_to(np.asarray(yaw_rad, dtype=np.float64).reshape(-1, 1), (N, P))
        targets, yaw_flat, R_des = self._prepare(t, yaws)
        q, branch, reach = self._path_branches(targets, R_des, N, P)
        if not verify and self._closed is not None:
            res = IKResult(q, reach & self.kinematics.within_limits(q), np.full(N * P, np.nan),
                           np.full(N * P, np.nan), branch)
        else:
            res = IKResult(q, *self._errors(q, targets, R_des), branch)
            if self.refine and not res.ok.all():
                self._refine_paths(res, reach, targets, yaw_flat, R_des, N, P)
        return res.reshaped((P,) if single else (N, P))

    def _path_branches(self, targets: np.ndarray, R_des: np.ndarray, N: int, P: int) -> tuple[np.ndarray, ...]:
        """Per path the branch valid at the most poses (first max = preferred): q ``(N*P, 7)`` clipped to the
        limits, branch ``(N*P,)``, reach ``(N*P,)``; without a closed form the home pose, branch -1."""
        if self._closed is not None:
            q_all, reach = self._closed.solve(targets, R_des)
            valid = (reach[:, None] & self.kinematics.within_limits(q_all)).reshape(N, P, len(BRANCHES))
            best = np.argmax(valid.sum(axis=1), axis=1)  # (N,), first max = preferred branch
            q = q_all.reshape(N, P, len(BRANCHES), 7)[np.arange(N), :, best]  # (N, P, 7)
            q = q.reshape(N * P, 7)
            branch = np.repeat(best, P)
        else:
            reach = np.ones(N * P, dtype=bool)
            q = np.tile(self.home_q, (N * P, 1))
            branch = np.full(N * P, -1)
        return np.clip(q, self.joint_limits[:, 0], self.joint_limits[:, 1]), branch, reach

    def _refine_paths(self, res: IKResult, reach: np.ndarray, targets: np.ndarray, yaw_flat: np.ndarray,
                      R_des: np.ndarray, N: int, P: int) -> None:
        """DLS on every reachable pose the branch leaves unsolved, in path order, seeded by the solved
        predecessor, else (no closed form) the generic seed, else the pose's own clipped branch."""
        ok2, reach2 = res.ok.reshape(N, P), reach.reshape(N, P)
        for n in range(N):
            if ok2[n].all():
                continue
            for j in range(P):
                i = n * P + j
                if res.ok[i] or not reach2[n, j]:
                    continue
                if j > 0 and res.ok[i - 1]:
                    seed = res.q[i - 1]
                elif self._closed is None:
                    seed = generic_seed(self.kinematics, targets[i], yaw_flat[i])
                else:
                    seed = res.q[i]
                self._try_dls(res, i, seed, targets, R_des)

    # ------------------------------------------------------------------ general tool rotations
    def solve_oriented_paths(self, targets_m: np.ndarray, R_des: np.ndarray) -> IKResult:
        """Closed-form paths with a general (per path) tool rotation, ONE branch per path (as
        :meth:`solve_descent` with ``verify=False``): for the horizontal slide-in grasps of the 3D level.

        :param targets_m: world tcp positions ``(N, P, 3)`` [m], in path order.
        :param R_des: world tool rotations ``(N, 3, 3)`` (columns = tcp x, y, z axes), one per path.
        :returns: an :class:`IKResult` with leading shape ``(N, P)``; ``ok`` says the closed form reached the
            pose within the joint limits (the caller verifies the tool pose with MuJoCo kinematics); errors
            are NaN, nothing is refined.
        :raises ValueError: for a robot without a closed form (``lbr_lengths_m`` is None).
        """
        if self._closed is None:
            raise ValueError(f"robot {self.robot.name!r} has no closed form (lbr_lengths_m); oriented paths need one")
        t = np.asarray(targets_m, dtype=np.float64)
        N, P = t.shape[:2]
        R = np.repeat(np.asarray(R_des, dtype=np.float64).reshape(N, 1, 3, 3), P, axis=1).reshape(N * P, 3, 3)
        q, branch, reach = self._path_branches(t.reshape(N * P, 3), R, N, P)
        res = IKResult(q, reach & self.kinematics.within_limits(q), np.full(N * P, np.nan), np.full(N * P, np.nan),
                       branch)
        return res.reshaped((N, P))
