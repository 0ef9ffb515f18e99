"""The thesis's assembly graph (Sec. 4.2) as padded numpy arrays.

For an assembly with N parts and M surfaces at state ``S`` (bitmask of placed parts):

* part nodes ``[assembled-flag, part-type, part-id]`` (N, 3);
* surface nodes ``[surface-type, surface-id]`` (M, 2);
* surface-to-part membership: ``surface_part[j]`` is the part owning surface j;
* the complete surface-surface relation matrix R (M, M): ``1`` for two different surfaces of the same
  part, ``-1`` for orthogonal surfaces, otherwise the distance between the two parallel face planes in
  **metres** (the thesis gives centimetres; networks that read centimetres say so in their config,
  :attr:`agents.features.FeatureConfig.relation_unit_m`); ``0`` on the diagonal (self loops).

Only relative distances enter, so the graph is invariant to rotating or mirroring the whole assembly
(up to the renumbering those transformations induce). It does NOT see where the assembly sits relative to
the robot base, although reachability depends on it; :mod:`asp_gym.geometry` gives that
information (positions in the robot base frame, in metres) for learners that want it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from asp_gym.assembly import Assembly
from asp_gym.geometry import surface_offsets_m

__all__ = ["AssemblyGraph", "surface_relation_matrix"]

_AXIS = {"+x": 0, "-x": 0, "+y": 1, "-y": 1}


def surface_relation_matrix(assembly: Assembly) -> np.ndarray:
    """The (M, M) float32 relation matrix of the thesis (see the module docstring)."""
    surfs = assembly.surfaces
    part = np.array([s.part for s in surfs])
    axis = np.array([_AXIS[s.normal] for s in surfs])
    offset_m = surface_offsets_m(assembly)
    dist = np.abs(offset_m[:, None] - offset_m[None, :])
    rel = np.where(axis[:, None] == axis[None, :], dist, -1.0)
    rel = np.where(part[:, None] == part[None, :], 1.0, rel)
    np.fill_diagonal(rel, 0.0)
    return np.round(rel, 8).astype(np.float32)  # 0.01 um: rounds off the float noise of the mm offsets


@dataclass(frozen=True, eq=False)
class AssemblyGraph:
    """State-independent arrays of an assembly's graph; :meth:`part_features` adds the state.

    :param part_type: (N,) int64 part-type codes.
    :param surface_type: (M,) int64 surface-type codes.
    :param surface_part: (M,) int64 owning part of each surface.
    :param relation: (M, M) float32 surface-surface relation matrix (distances [m]).
    """

    part_type: np.ndarray
    surface_type: np.ndarray
    surface_part: np.ndarray
    relation: np.ndarray

    @classmethod
    def from_assembly(cls, assembly: Assembly) -> AssemblyGraph:
        surfs = assembly.surfaces
        g = cls(
            part_type=assembly.part_types.copy(),
            surface_type=np.array([int(s.type) for s in surfs], dtype=np.int64),
            surface_part=np.array([s.part for s in surfs], dtype=np.int64),
            relation=surface_relation_matrix(assembly),
        )
        for a in (g.part_type, g.surface_type, g.surface_part, g.relation):
            a.setflags(write=False)
        return g

    @property
    def num_parts(self) -> int:
        return int(self.part_type.shape[0])

    @property
    def num_surfaces(self) -> int:
        return int(self.surface_type.shape[0])

    def assembled_flags(self, state: int) -> np.ndarray:
        """(N,) float32 assembled-flag of each part in ``state``."""
        return ((state >> np.arange(self.num_parts)) & 1).astype(np.float32)

    def part_features(self, state: int) -> np.ndarray:
        """(N, 3) float32 ``[assembled-flag, part-type, part-id]``."""
        n = self.num_parts
        return np.stack(
            [self.assembled_flags(state), self.part_type.astype(np.float32), np.arange(n, dtype=np.float32)],
            axis=1,
        )

    def surface_features(self) -> np.ndarray:
        """(M, 2) float32 ``[surface-type, surface-id]``."""
        return np.stack(
            [self.surface_type.astype(np.float32), np.arange(self.num_surfaces, dtype=np.float32)], axis=1
        )
