"""The observation of ``AssemblySeq3D-v0``: its space and the padded arrays of a 3D assembly at a state.

The flat observation's keys (:mod:`asp_gym.envs.observation`) with the 3D graph of :mod:`asp_gym.graph3d`
(six surfaces per part), plus each part's pose in the robot base frame and its stable / held flags in the
state; :class:`asp_gym.envs.AssemblySeq3DEnv` documents every key. The state-independent arrays are built once
per assembly (:meth:`ObservationLayout3D.static`); an observation copies them and writes the state's flags.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from asp_gym.assembly3d import Assembly3D
from asp_gym.envs.observation import ObservationLayout, _assembled_flags, _padded
from asp_gym.geometry import MAX_DISTANCE_M, base_pose
from asp_gym.graph3d import SURFACES_PER_PART_3D, AssemblyGraph3D
from asp_gym.parts import FRAME_PART_TYPES, SurfaceType
from asp_gym.sim.robot import RobotSpec, get_robot

__all__ = ["ObservationLayout3D", "part_pose_m"]

_MM_PER_M = 1000.0


def part_pose_m(assembly: Assembly3D, robot: RobotSpec | str | None = None) -> np.ndarray:
    """(N, 12) float32 ``[x, y, z, r00, r01, ..., r22]``: each part's bounding-box centre [m] and rotation
    matrix (row-major, the part's local axes in the base frame's coordinates) in the robot base frame."""
    spec = get_robot(robot) if robot is None or isinstance(robot, str) else robot
    pose = base_pose(spec)
    x = np.array([p.x_mm for p in assembly.parts]) / _MM_PER_M
    y = np.array([p.y_mm for p in assembly.parts]) / _MM_PER_M
    z = np.array([p.z_mm for p in assembly.parts]) / _MM_PER_M - float(spec.base_pos_m[2])
    bx, by = pose.to_base(x, y)
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    to_base = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # R_base^T
    rot = np.stack([to_base @ p.orientation.matrix for p in assembly.parts]).reshape(-1, 9)
    out = np.column_stack([bx, by, z, np.round(rot, 12)])
    return out.astype(np.float32).reshape(assembly.num_parts, 12)


@dataclass(frozen=True)
class ObservationLayout3D:
    """Padding and optional keys of a 3D observation.

    :param max_parts: part slots ``P``; surfaces get ``M = 6 P`` slots.
    :param robot: the :class:`~asp_gym.sim.RobotSpec` whose base frame ``part_pose`` and ``part_workspace`` use.
    :param workspace_features: add ``part_workspace`` (``[radius, x, y]`` [m] as on the flat level).
    """

    max_parts: int
    robot: RobotSpec
    workspace_features: bool = False

    @property
    def max_surfaces(self) -> int:
        return SURFACES_PER_PART_3D * self.max_parts

    def space(self) -> spaces.Dict:
        """The ``Dict`` observation space (bounds: lengths within :data:`~asp_gym.geometry.MAX_DISTANCE_M`)."""
        p, m, d = self.max_parts, self.max_surfaces, MAX_DISTANCE_M
        pose_lo = np.tile(np.array([-d] * 3 + [-1.0] * 9, np.float32), (p, 1))
        obs = {
            "part_features": spaces.Box(0.0, float(max(len(FRAME_PART_TYPES) - 1, p - 1)), (p, 3), np.float32),
            "part_mask": spaces.MultiBinary(p),
            "part_pose": spaces.Box(pose_lo, -pose_lo, (p, 12), np.float32),
            "part_status": spaces.MultiBinary((p, 2)),
            "surface_features": spaces.Box(0.0, float(max(max(SurfaceType), m - 1)), (m, 2), np.float32),
            "surface_mask": spaces.MultiBinary(m),
            "surface_part": spaces.Box(0, p - 1, (m,), np.int64),
            "surface_relation": spaces.Box(-1.0, d, (m, m), np.float32),
            "surface_relation_axis": spaces.Box(0, 3, (m, m), np.int8),
        }
        if self.workspace_features:
            obs["part_workspace"] = spaces.Box(-d, d, (p, 3), np.float32)
        return spaces.Dict(obs)

    def static(self, assembly: Assembly3D) -> tuple[AssemblyGraph3D, dict[str, np.ndarray]]:
        """The graph of ``assembly`` and its padded state-independent arrays (read-only; flags of state 0)."""
        g = AssemblyGraph3D.from_assembly(assembly)
        n, k, p, m = g.num_parts, g.num_surfaces, self.max_parts, self.max_surfaces
        pose = part_pose_m(assembly, self.robot)
        static = {
            "part_features": _padded((p, 3), g.part_features(0)),
            "part_mask": _padded((p,), np.ones(n), np.int8),
            "part_pose": _padded((p, 12), pose),
            "part_status": np.zeros((p, 2), np.int8),
            "surface_features": _padded((m, 2), g.surface_features()),
            "surface_mask": _padded((m,), np.ones(k), np.int8),
            "surface_part": _padded((m,), g.surface_part, np.int64),
            "surface_relation": _padded((m, m), g.relation),
            "surface_relation_axis": _padded((m, m), g.relation_axis, np.int8),
        }
        if self.workspace_features:
            radius = np.hypot(pose[:, 0], pose[:, 1])
            static["part_workspace"] = _padded((p, 3), np.column_stack([radius, pose[:, 0], pose[:, 1]]))
        for v in static.values():
            v.setflags(write=False)
        return g, static

    @staticmethod
    def observe(static: dict[str, np.ndarray], num_parts: int, state: int, held: int) -> dict[str, np.ndarray]:
        """A fresh observation: copies of ``static`` with the assembled-flags of ``state`` and the stable /
        held flags (``held``: bitmask of the placed parts in held clusters)."""
        obs = ObservationLayout.observe(static, num_parts, state)
        status = obs["part_status"]
        if held:
            flags = _assembled_flags(num_parts)  # the flags of every bitmask (None above 12 parts)
            placed, held_flags = (flags[state], flags[held]) if flags is not None else (
                (state >> np.arange(num_parts)) & 1, (held >> np.arange(num_parts)) & 1)
            status[:num_parts, 0] = placed * (1 - held_flags)
            status[:num_parts, 1] = held_flags
        else:
            status[:num_parts, 0] = obs["part_features"][:num_parts, 0]  # every placed part stands
        return obs
