"""A robot as plain data in checkpoints and result files: :func:`robot_to_plain` and :func:`robot_from_plain`
(used by every checkpoint writer and reader: :mod:`agents.checkpoint`, the validity models)."""

from __future__ import annotations

from typing import Any

__all__ = ["robot_to_plain", "robot_from_plain"]


def robot_to_plain(robot) -> dict[str, Any]:
    """``{"name", "base_pos_m", "base_yaw_deg"}`` of a :class:`~asp_gym.sim.RobotSpec` (plain data)."""
    return {"name": robot.name, "base_pos_m": [float(v) for v in robot.base_pos_m],
            "base_yaw_deg": float(robot.base_yaw_deg)}


def robot_from_plain(d: dict[str, Any] | None):
    """The :class:`~asp_gym.sim.RobotSpec` of :func:`robot_to_plain` data (None: the default robot).

    A robot whose recorded base pose differs from the registered one keeps the recorded pose.
    """
    from asp_gym.sim.robot import get_robot

    if not d:
        return get_robot(None)
    spec = get_robot(d["name"])
    pos = tuple(float(v) for v in d.get("base_pos_m", spec.base_pos_m))
    yaw = float(d.get("base_yaw_deg", spec.base_yaw_deg))
    if pos != tuple(spec.base_pos_m) or yaw != spec.base_yaw_deg:
        spec = spec.with_base(pos, yaw)
    return spec
