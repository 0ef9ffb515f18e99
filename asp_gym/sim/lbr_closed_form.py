"""The closed-form top-down IK of the LBR family (spherical shoulder and wrist, axes z y z -y z y z) with
joint3 fixed at 0: its 8 joint-space branches (see :data:`BRANCHES` and :mod:`asp_gym.sim.ik`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from asp_gym.sim.arm_kinematics import ArmKinematics
from asp_gym.sim.rotations import wrap_angle

__all__ = ["BRANCHES", "LBRClosedForm"]

BRANCHES: tuple[tuple[int, int, int], ...] = (
    (+1, +1, +1),
    (-1, +1, +1),
    (+1, +1, -1),
    (-1, +1, -1),
    (+1, -1, +1),
    (-1, -1, +1),
    (+1, -1, -1),
    (-1, -1, -1),
)
"""Closed-form branches in preference order, as (shoulder, elbow, wrist).

* shoulder +1: joint1 = azimuth of the wrist centre; -1: joint1 turned by 180 deg with joint2, joint4
  and joint6 negated and joint7 turned by 180 deg -- the SAME link and tool poses, other joint angles
  (it helps where joint1 or joint7 would leave its range).
* elbow +1: elbow above the shoulder-wrist line ("elbow up"); -1: below.
* wrist +1: joint6 has the sign of ``shoulder``; -1: the flipped wrist (joint5 and joint7 + 180 deg,
  joint6 negated; same link poses from link6 on). For top-down grasps joint5 is then 180 deg, beyond
  its limit, so flipped wrists are rarely valid.

So there are only two physically different arm poses (elbow up / down). Index into this tuple =
:attr:`IKResult.branch`."""

_S = np.array([b[0] for b in BRANCHES], dtype=np.float64)
_W = np.array([b[2] for b in BRANCHES], dtype=np.float64)
# Branch b from the front-facing solution with the same elbow, q_b = wrap(q_front * _SIGN[b] + _OFFSET[b]):
# shoulder -1 turns joint1 by pi, negates joints 2, 4, 6 and turns joint7 by -pi; a wrist flip turns
# joints 5 and 7 by pi and negates joint 6.
_ELBOW_IDX = np.array([0 if b[1] > 0 else 1 for b in BRANCHES])
_SIGN = np.ones((len(BRANCHES), 7))
_SIGN[:, 1] = _S
_SIGN[:, 3] = _S
_SIGN[:, 5] = _S * _W
_OFFSET = np.zeros((len(BRANCHES), 7))
_OFFSET[:, 0] = np.where(_S < 0, np.pi, 0.0)
_OFFSET[:, 4] = np.where(_W < 0, np.pi, 0.0)
_OFFSET[:, 6] = np.where(_S < 0, -np.pi, 0.0) + np.where(_W < 0, np.pi, 0.0)


@dataclass(frozen=True, eq=False)
class LBRClosedForm:
    """The closed form of one LBR-type robot at its base pose.

    :param lengths_m: ``(d_bs, d_se, d_ew, d_wf)`` [m] (:attr:`RobotSpec.lbr_lengths_m
        <asp_gym.sim.robot.RobotSpec.lbr_lengths_m>`).
    :param tool_length_m: flange to tool site along the approach axis [m].
    :param base_pos: world position of the base ``(3,)`` [m].
    :param base_R: world rotation of the base ``(3, 3)``.
    :param R_7tcp: the fixed link7 -> tcp rotation ``(3, 3)``.
    :param c4_min: cos of joint4's largest bend (the inner reach bound).
    """

    lengths_m: tuple[float, float, float, float]
    tool_length_m: float
    base_pos: np.ndarray
    base_R: np.ndarray
    R_7tcp: np.ndarray
    c4_min: float

    @classmethod
    def of(cls, kin: ArmKinematics) -> LBRClosedForm | None:
        """The closed form of ``kin``'s robot, read from its compiled model; None without ``lbr_lengths_m``."""
        if kin.robot.lbr_lengths_m is None:
            return None
        return cls(tuple(kin.robot.lbr_lengths_m), kin.robot.tool_length_m, kin.base_pos, kin.base_R,
                   kin.R_7tcp, kin.c4_min)

    def solve(self, targets: np.ndarray, R_des: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """All 8 branches for targets ``(N, 3)`` [m] with tool rotations ``R_des`` ``(N, 3, 3)`` (world): q
        ``(N, 8, 7)`` [rad] (not clipped to the joint limits) and reach ``(N,)`` (wrist centre within the arm's
        span).

        Only the two elbow solutions of the front-facing branch need trigonometry; the others follow
        from the LBR's joint symmetries (see :data:`BRANCHES`). Written for few numpy calls: small
        batches are dominated by per-call overhead.
        """
        d_bs, d_se, d_ew, d_wf = self.lengths_m
        d_w = d_wf + self.tool_length_m
        n = targets.shape[0]
        Rb = self.base_R
        p = (targets - self.base_pos) @ Rb  # base frame
        # link7 orientation in the base frame, Rb^T R_des R_7tcp^T, as two plain matrix products
        X = (R_des.reshape(-1, 3) @ self.R_7tcp.T).reshape(n, 3, 3)
        R7 = (X.transpose(0, 2, 1).reshape(-1, 3) @ Rb).reshape(n, 3, 3).transpose(0, 2, 1)
        w = p - d_w * R7[:, :, 2]  # wrist centre
        vx, vy, h = w[:, 0], w[:, 1], w[:, 2] - d_bs
        r = np.hypot(vx, vy)
        c4 = (r * r + h * h - (d_se * d_se + d_ew * d_ew)) / (2.0 * d_se * d_ew)
        # |shoulder-wrist| depends on joint4 alone: beyond the stretched arm, or closer than joint4's
        # limit allows, no joint3 can help (those targets are not refined by DLS)
        reach = (c4 <= 1.0 + 1e-9) & (c4 >= self.c4_min - 1e-9)
        c4 = np.minimum(np.maximum(c4, -1.0), 1.0)
        acos4 = np.arccos(c4)
        az = np.arctan2(vy, vx)
        c1, s1 = np.cos(az), np.sin(az)
        beta = np.arctan2(d_ew * np.sqrt(1.0 - c4 * c4), d_se + d_ew * c4)
        phi = np.arctan2(r, h)
        # front branch (joint1 = azimuth); column 0 elbow up (q4 = -acos), column 1 elbow down
        qf = np.zeros((n, 2, 7))
        qf[:, :, 0] = az[:, None]
        qf[:, 0, 1] = phi - beta
        qf[:, 1, 1] = phi + beta
        qf[:, 0, 3] = -acos4
        qf[:, 1, 3] = acos4
        g = qf[:, :, 1] - qf[:, :, 3]  # forearm angle from the arm axis, about joint2's axis
        cg, sg = np.cos(g)[..., None], np.sin(g)[..., None]
        # A = Rz(-q1) R7 (rows), M = Ry(-g) A = R_04^T R7 = Rz(q5) Ry(q6) Rz(q7)
        R7_0, R7_1, R7_2 = R7[:, 0, :], R7[:, 1, :], R7[:, 2, :]
        A0 = (c1[:, None] * R7_0 + s1[:, None] * R7_1)[:, None, :]
        A1 = -s1[:, None] * R7_0 + c1[:, None] * R7_1
        M0 = cg * A0 - sg * R7_2[:, None, :]
        M2 = sg * A0 + cg * R7_2[:, None, :]
        m02, m12, m10 = M0[..., 2], A1[:, None, 2], A1[:, None, 0]
        sb = np.hypot(m02, m12)
        qf[:, :, 5] = np.arctan2(sb, M2[..., 2])
        if np.all(sb >= 1e-10):
            qf[:, :, 4] = np.arctan2(m12, m02)
            qf[:, :, 6] = np.arctan2(M2[..., 1], -M2[..., 0])
        else:  # wrist straight: only q5 + q7 is defined; take q5 = 0
            singular = sb < 1e-10
            qf[:, :, 4] = np.where(singular, 0.0, np.arctan2(m12, m02))
            qf[:, :, 6] = np.where(singular, np.arctan2(m10, M0[..., 0]), np.arctan2(M2[..., 1], -M2[..., 0]))
        return wrap_angle(qf[:, _ELBOW_IDX] * _SIGN + _OFFSET), reach
