"""Gymnasium environments of asp_gym."""

from asp_gym.envs.assembly_seq import AssemblySeqEnv
from asp_gym.envs.assembly_seq3d import AssemblySeq3DEnv

__all__ = ["AssemblySeqEnv", "AssemblySeq3DEnv"]
