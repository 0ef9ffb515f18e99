"""The robot-only MuJoCo model the IK solves and verifies on: forward kinematics and the Jacobian of the tool
site, joint limits, the ``home`` pose, and the fixed frames the closed form needs."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from asp_gym.sim.robot import RobotSpec
from asp_gym.sim.scene import ROBOT_PREFIX

__all__ = ["ArmKinematics"]


class ArmKinematics:
    """A robot-only MuJoCo model: an empty world into which the robot MJCF is attached (with
    ``mujoco.MjSpec``, name prefix :data:`~asp_gym.sim.scene.ROBOT_PREFIX`, as in the scenes) at ``robot.base_pos_m`` / ``robot.base_yaw_deg``.

    :param robot: the robot.

    Attributes: ``robot``, ``model`` / ``data``, ``joint_limits`` ``(7, 2)`` [rad], ``arm_qpos_adr``
    ``(7,)``, ``arm_dof_adr`` ``(7,)``, ``finger_qpos_adr`` ``(2,)`` (addresses in ``model``), ``site_id``
    (tool site), ``home_q`` ``(7,)`` (the MJCF's ``home`` keyframe, clipped to the limits); in the base
    frame, read from the compiled model: ``base_pos`` ``(3,)`` and ``base_R`` ``(3, 3)`` (world), ``R_7tcp``
    (link7 -> tcp rotation), ``home_tcp_b`` and ``home_yaw_b`` (the tcp at ``home_q``), ``axis7_z``
    (z of joint7's axis at home), ``c4_min`` (cos of joint4's largest bend).
    """

    def __init__(self, robot: RobotSpec) -> None:
        self.robot = robot
        robot_spec = robot.load_spec()
        home = self._home_from(robot_spec)
        world = mujoco.MjSpec()
        world.option.integrator = robot_spec.option.integrator  # avoids an attach-conflict warning
        yaw = math.radians(robot.base_yaw_deg)
        frame = world.worldbody.add_frame(
            pos=list(robot.base_pos_m), quat=[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        )
        frame.attach_body(robot_spec.body("base"), ROBOT_PREFIX, "")
        self.model = m = world.compile()
        self.data = d = mujoco.MjData(m)

        arm_ids = [m.joint(ROBOT_PREFIX + j).id for j in robot.arm_joints]
        finger_ids = [m.joint(ROBOT_PREFIX + j).id for j in robot.finger_joints]
        self.arm_qpos_adr = m.jnt_qposadr[arm_ids].copy()
        self.arm_dof_adr = m.jnt_dofadr[arm_ids].copy()
        self.finger_qpos_adr = m.jnt_qposadr[finger_ids].copy()
        self.joint_limits = m.jnt_range[arm_ids].copy()
        self.site_id = m.site(ROBOT_PREFIX + robot.tool_site).id
        self.home_q = np.clip(home[0], self.joint_limits[:, 0], self.joint_limits[:, 1])
        lo4, hi4 = self.joint_limits[3]
        self.c4_min = math.cos(min(max(-lo4, hi4), math.pi))

        d.qpos[:] = m.qpos0
        d.qpos[self.finger_qpos_adr] = home[1]
        a = self.arm_qpos_adr
        self._qslice = (
            slice(int(a[0]), int(a[0]) + 7) if np.array_equal(a, np.arange(a[0], a[0] + 7)) else None
        )
        self.site_xpos = d.site_xpos[self.site_id]
        """The tool site's world position ``(3,)``: a view, current after each kinematics call."""
        self.site_xmat = d.site_xmat[self.site_id]
        """The tool site's world rotation ``(9,)`` (row-major): a view, like :attr:`site_xpos`."""
        self.jacp = np.zeros((3, m.nv))
        self.jacr = np.zeros((3, m.nv))
        self._read_frames(arm_ids[-1])

    def _home_from(self, robot_spec: mujoco.MjSpec) -> tuple[np.ndarray, np.ndarray]:
        """(arm q, finger q) of the MJCF's ``home`` keyframe (zeros if it has none)."""
        m = robot_spec.copy().compile()
        qpos = m.qpos0.copy()
        if m.nkey:
            try:
                qpos = m.key("home").qpos.copy()
            except KeyError:
                qpos = m.key_qpos[0].copy()
        arm = np.array([qpos[m.joint(j).qposadr[0]] for j in self.robot.arm_joints])
        fingers = np.array([qpos[m.joint(j).qposadr[0]] for j in self.robot.finger_joints])
        return arm, fingers

    def _read_frames(self, joint7: int) -> None:
        """Base frame and the fixed link7 -> tcp rotation (all joints 0), the tcp at home (the DLS seed)."""
        m, d = self.model, self.data
        self.set_q(np.zeros(7))
        mujoco.mj_kinematics(m, d)
        base_id = m.body(ROBOT_PREFIX + "base").id
        self.base_pos = d.xpos[base_id].copy()
        self.base_R = d.xmat[base_id].reshape(3, 3).copy()
        R7 = d.xmat[m.jnt_bodyid[joint7]].reshape(3, 3)
        self.R_7tcp = R7.T @ self.site_xmat.reshape(3, 3)
        self.set_q(self.home_q)
        mujoco.mj_kinematics(m, d)
        self.home_tcp_b = self.base_R.T @ (self.site_xpos - self.base_pos)
        x_axis = self.base_R.T @ self.site_xmat.reshape(3, 3)[:, 0]
        self.home_yaw_b = math.atan2(x_axis[1], x_axis[0])
        self.axis7_z = float((self.base_R.T @ d.xaxis[joint7])[2])

    def set_q(self, q: np.ndarray) -> None:
        """Write arm joint angles ``(7,)`` [rad] into ``data.qpos`` (no kinematics run)."""
        if self._qslice is not None:
            self.data.qpos[self._qslice] = q
        else:
            self.data.qpos[self.arm_qpos_adr] = q

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo forward kinematics of the tool site.

        :param q: arm joint angles ``(..., 7)`` [rad].
        :returns: world positions ``(..., 3)`` [m] and rotation matrices ``(..., 3, 3)`` (columns = axes).
        """
        q = np.asarray(q, dtype=np.float64)
        flat = q.reshape(-1, 7)
        n = flat.shape[0]
        pos = np.empty((n, 3))
        mat = np.empty((n, 9))
        m, d = self.model, self.data
        kin = mujoco.mj_kinematics
        xpos, xmat = self.site_xpos, self.site_xmat
        if self._qslice is not None:
            qv = d.qpos[self._qslice]
            for i in range(n):
                qv[:] = flat[i]
                kin(m, d)
                pos[i] = xpos
                mat[i] = xmat
        else:
            for i in range(n):
                d.qpos[self.arm_qpos_adr] = flat[i]
                kin(m, d)
                pos[i] = xpos
                mat[i] = xmat
        return pos.reshape(q.shape[:-1] + (3,)), mat.reshape(q.shape[:-1] + (3, 3))

    def jacobian(self) -> None:
        """Fill :attr:`jacp` / :attr:`jacr` (``(3, nv)``) with the tool site's Jacobian at the current
        ``data.qpos``, after ``mj_kinematics`` has run there."""
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_jacSite(self.model, self.data, self.jacp, self.jacr, self.site_id)

    def site_jacobian(self, q: np.ndarray) -> np.ndarray:
        """The tool site's ``(6, 7)`` Jacobian at ``q`` (rows: linear [m/rad], then angular [rad/rad],
        both in the world frame), from ``mj_jacSite``."""
        self.set_q(np.asarray(q, dtype=np.float64))
        mujoco.mj_kinematics(self.model, self.data)
        self.jacobian()
        return np.vstack([self.jacp[:, self.arm_dof_adr], self.jacr[:, self.arm_dof_adr]])

    def within_limits(self, q: np.ndarray, eps: float = 1e-9) -> np.ndarray:
        """``(...)`` bool: every joint of ``q`` ``(..., 7)`` within its limits (to ``eps`` [rad])."""
        lo, hi = self.joint_limits[:, 0], self.joint_limits[:, 1]
        return np.maximum(lo - q, q - hi).max(axis=-1) <= eps

    def limit_violation(self, q: np.ndarray) -> np.ndarray:
        """``(...)`` total distance [rad] of the joints of ``q`` ``(..., 7)`` beyond their limits."""
        lo, hi = self.joint_limits[:, 0], self.joint_limits[:, 1]
        return np.sum(np.maximum(lo - q, 0.0) + np.maximum(q - hi, 0.0), axis=-1)
