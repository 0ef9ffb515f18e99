"""Damped least squares refinement of the top-down IK (all 7 joints, joint limits by clamping with a small
active set), and the seed it starts from where no closed-form branch helps."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from asp_gym.sim.arm_kinematics import ArmKinematics
from asp_gym.sim.rotations import rotation_vector, wrap_angle

__all__ = ["dls_solve", "generic_seed"]


def dls_solve(
    kin: ArmKinematics, q0: np.ndarray, target: np.ndarray, R_des: np.ndarray, *, max_iter: int, damping: float,
    pos_tol_m: float, rot_tol_rad: float,
) -> np.ndarray:
    """Damped least squares from ``q0`` ``(7,)`` [rad] towards one tool pose: ``target`` ``(3,)`` [m],
    ``R_des`` ``(3, 3)`` (6-D task, all 7 joints); stops early within a tenth of both tolerances.

    Joint limits: each step is clamped, and a joint that sits at a limit and would be pushed past it
    is dropped from that step's solve (a small active set), so the others take over its share
    instead of stalling.

    :param max_iter: iterations at most.
    :param damping: damping ``lambda`` of the least-squares step (units of the task error, m/rad).
    """
    lo, hi = kin.joint_limits[:, 0], kin.joint_limits[:, 1]
    q = np.clip(np.asarray(q0, dtype=np.float64), lo, hi)
    lam2 = damping**2
    dofs = kin.arm_dof_adr
    J = np.empty((6, 7))
    e = np.empty(6)
    eye6 = np.eye(6)
    for _ in range(max_iter):
        kin.set_q(q)
        mujoco.mj_kinematics(kin.model, kin.data)
        e[:3] = target - kin.site_xpos
        e[3:] = rotation_vector(R_des @ kin.site_xmat.reshape(3, 3).T)
        if (
            np.linalg.norm(e[:3]) < 0.1 * pos_tol_m
            and np.linalg.norm(e[3:]) < 0.1 * rot_tol_rad
        ):
            break
        kin.jacobian()
        J[:3] = kin.jacp[:, dofs]
        J[3:] = kin.jacr[:, dofs]
        # active set: a joint at a limit that the step pushes further out is left out of the solve
        free = np.ones(7, dtype=bool)
        for _ in range(3):
            Jf = J * free
            dq = Jf.T @ np.linalg.solve(Jf @ Jf.T + lam2 * eye6, e)
            blocked = free & (((q <= lo) & (dq < 0.0)) | ((q >= hi) & (dq > 0.0)))
            if not blocked.any():
                break
            free &= ~blocked
        step = float(np.max(np.abs(dq)))
        if step > 0.5:
            dq *= 0.5 / step
        q = np.clip(q + dq, lo, hi)
    return q


def generic_seed(kin: ArmKinematics, target: np.ndarray, yaw: float) -> np.ndarray:
    """A DLS seed ``(7,)`` [rad] for a robot without a closed form (or a target none of its branches
    solves): the home pose turned about joint1 toward ``target`` [m], joint7 turned toward ``yaw`` [rad]."""
    lo, hi = kin.joint_limits[:, 0], kin.joint_limits[:, 1]
    p = kin.base_R.T @ (target - kin.base_pos)
    yaw_b = yaw - math.atan2(kin.base_R[1, 0], kin.base_R[0, 0])
    dq1 = float(
        wrap_angle(np.float64(math.atan2(p[1], p[0]) - math.atan2(kin.home_tcp_b[1], kin.home_tcp_b[0])))
    )
    q = kin.home_q.copy()
    q[0] += dq1
    if abs(kin.axis7_z) > 0.5:
        dyaw = float(wrap_angle(np.float64(yaw_b - kin.home_yaw_b - dq1)))
        q[6] += dyaw / math.copysign(1.0, kin.axis7_z)
        if q[6] > hi[6]:
            q[6] -= 2 * math.pi
        elif q[6] < lo[6]:
            q[6] += 2 * math.pi
    return np.clip(q, lo, hi)
