"""The assembly graph of the 3D level (``frames3d``): six surfaces per part, relations in 3D.

The thesis's outlook (Sec. 7.2, item 1) asks for 3D structures with six surfaces per part and parallel /
orthogonal relations in 3D. For an :class:`~asp_gym.assembly3d.Assembly3D` with N parts and M = 6 N surfaces
(the faces of each part's bounding box, :attr:`~asp_gym.assembly3d.Assembly3D.surfaces`, numbered part by
part in the order +z, +y, +x, -y, -x, -z):

* part nodes ``[assembled-flag, part-type, part-id]`` (N, 3), as on the flat level (part types 0-4);
* surface nodes ``[surface-type, surface-id]`` (M, 2) (:func:`asp_gym.parts.frame_surface_type`);
* ``surface_part[j]``: the part owning surface j;
* the relation matrix R (M, M), the flat level's rule in 3D: ``1`` for two different surfaces of the same
  part, ``-1`` for orthogonal surfaces of different parts, otherwise the distance [m] between the two
  parallel face planes (along their common normal axis); ``0`` on the diagonal;
* the axis matrix A (M, M) int8: ``1``, ``2`` or ``3`` when surfaces i != j are parallel with normals along
  world x, y or z (the same part included), ``0`` otherwise (orthogonal pairs and the diagonal). With
  gravity, z is not like x and y, so the graph names the axis of every parallel pair; it stays invariant to
  translating the assembly and to mirroring it in x or y (up to the renumbering that induces).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from asp_gym.assembly3d import Assembly3D
from asp_gym.graph import AssemblyGraph

__all__ = ["AssemblyGraph3D", "surface_relations_3d", "SURFACES_PER_PART_3D"]

SURFACES_PER_PART_3D = 6
"""Surface nodes per part on the 3D level (every face of the bounding box)."""

_AXIS = {"x": 0, "y": 1, "z": 2}
_MM_PER_M = 1000.0


def surface_relations_3d(assembly: Assembly3D) -> tuple[np.ndarray, np.ndarray]:
    """The (M, M) float32 relation matrix R [m] and the (M, M) int8 axis matrix A (module docstring)."""
    surfs = assembly.surfaces
    part = np.array([s.part for s in surfs])
    axis = np.array([_AXIS[s.normal[1]] for s in surfs])
    offset_m = np.array([s.offset_mm for s in surfs], dtype=np.float64) / _MM_PER_M
    parallel = axis[:, None] == axis[None, :]
    same_part = part[:, None] == part[None, :]
    rel = np.where(parallel, np.abs(offset_m[:, None] - offset_m[None, :]), -1.0)
    rel = np.where(same_part, 1.0, rel)
    np.fill_diagonal(rel, 0.0)
    axes = np.where(parallel, axis[:, None] + 1, 0).astype(np.int8)
    np.fill_diagonal(axes, 0)
    return np.round(rel, 8).astype(np.float32), axes  # 0.01 um: rounds off the float noise of the mm offsets


@dataclass(frozen=True, eq=False)
class AssemblyGraph3D(AssemblyGraph):
    """State-independent arrays of a 3D assembly's graph; :meth:`part_features` adds the state.

    The fields of :class:`~asp_gym.graph.AssemblyGraph` (``relation`` in 3D) and:

    :param relation_axis: (M, M) int8 axis matrix A (module docstring).
    """

    relation_axis: np.ndarray | None = None

    @classmethod
    def from_assembly(cls, assembly: Assembly3D) -> AssemblyGraph3D:
        if not isinstance(assembly, Assembly3D):
            raise TypeError(f"AssemblyGraph3D.from_assembly: expected an Assembly3D, got {type(assembly).__name__} "
                            "(the flat level's graph is asp_gym.AssemblyGraph)")
        surfs = assembly.surfaces
        relation, axes = surface_relations_3d(assembly)
        g = cls(
            part_type=assembly.part_types.copy(),
            surface_type=np.array([int(s.type) for s in surfs], dtype=np.int64),
            surface_part=np.array([s.part for s in surfs], dtype=np.int64),
            relation=relation,
            relation_axis=axes,
        )
        for a in (g.part_type, g.surface_type, g.surface_part, g.relation, g.relation_axis):
            a.setflags(write=False)
        return g
