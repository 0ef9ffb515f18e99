"""MuJoCo side of asp_gym: robot descriptions, inverse kinematics and sequence animations."""

from asp_gym.sim.animation import render_sequence_gif
from asp_gym.sim.ik import IKResult, TopDownIK
from asp_gym.sim.robot import ROBOTS, RobotSpec, get_robot

__all__ = ["ROBOTS", "IKResult", "RobotSpec", "TopDownIK", "get_robot", "render_sequence_gif"]
