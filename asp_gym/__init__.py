"""asp_gym: learned robotic Assembly Sequence Planning.

``import asp_gym`` registers ``AssemblySeq-v0`` and the 3D level's ``AssemblySeq3D-v0``::

    import gymnasium as gym
    import asp_gym

    env = gym.make("AssemblySeq-v0", min_parts=3, max_parts=7)
    env3d = gym.make("AssemblySeq3D-v0", min_parts=3, max_parts=15, hold_budget=1)

Rendering offscreen needs ``MUJOCO_GL=egl`` (or ``osmesa``) in the environment before MuJoCo is imported.
"""

from __future__ import annotations

import gymnasium

from asp_gym.assembly import MAX_ASSEMBLY_PARTS, Assembly, Part
from asp_gym.assembly3d import Assembly3D, Part3D
from asp_gym.core import FailureReason, ValidityTable, parts_from_state, state_from_parts, successor
from asp_gym.errors import (
    AspGymError,
    InputFileError,
    InvalidAssemblyError,
    InvalidRobotError,
    OutputPathError,
)
from asp_gym.generator import AssemblyGenerator
from asp_gym.geometry import part_workspace_m, surface_contact_m, surface_workspace_m
from asp_gym.graph import AssemblyGraph, surface_relation_matrix
from asp_gym.orientation import Orientation
from asp_gym.overrides import with_changes
from asp_gym.parts import PART_DIMS, PartType, SurfaceType
from asp_gym.wrappers import FeasibilityFilter

__version__ = "0.1.0"

__all__ = [
    "Assembly",
    "Part",
    "Assembly3D",
    "Part3D",
    "Orientation",
    "PartType",
    "SurfaceType",
    "PART_DIMS",
    "MAX_ASSEMBLY_PARTS",
    "InvalidAssemblyError",
    "InvalidRobotError",
    "AspGymError",
    "InputFileError",
    "OutputPathError",
    "ValidityTable",
    "FailureReason",
    "state_from_parts",
    "parts_from_state",
    "successor",
    "AssemblyGenerator",
    "AssemblyGraph",
    "surface_relation_matrix",
    "part_workspace_m",
    "surface_workspace_m",
    "surface_contact_m",
    "AssemblySeqEnv",
    "AssemblySeq3DEnv",
    "PlacementChecker",
    "RobotSpec",
    "get_robot",
    "build_validity_table",
    "FeasibilityFilter",
    "with_changes",
    "__version__",
]

ENV_ID = "AssemblySeq-v0"
ENV_ID_3D = "AssemblySeq3D-v0"

for _id, _entry in ((ENV_ID, "asp_gym.envs.assembly_seq:AssemblySeqEnv"),
                    (ENV_ID_3D, "asp_gym.envs.assembly_seq3d:AssemblySeq3DEnv")):
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point=_entry, max_episode_steps=MAX_ASSEMBLY_PARTS)
del _id, _entry


def __getattr__(name: str):
    # The MuJoCo-backed names load on first use, so `import asp_gym` stays light.
    if name == "AssemblySeqEnv":
        from asp_gym.envs.assembly_seq import AssemblySeqEnv

        return AssemblySeqEnv
    if name == "AssemblySeq3DEnv":
        from asp_gym.envs.assembly_seq3d import AssemblySeq3DEnv

        return AssemblySeq3DEnv
    if name in ("PlacementChecker", "build_validity_table"):
        from asp_gym.sim import checker

        return getattr(checker, name)
    if name in ("RobotSpec", "get_robot"):
        from asp_gym.sim import robot

        return getattr(robot, name)
    raise AttributeError(f"module 'asp_gym' has no attribute {name!r}")
