"""The 3D level's assembly graph (``frames3d``) as model inputs: :class:`~agents.assembly_tensors.AssemblyTensors`
of an :class:`~asp_gym.assembly3d.Assembly3D`.

The graph is :class:`asp_gym.graph3d.AssemblyGraph3D` (the thesis's outlook, Sec. 7.2, item 1): six surfaces per
part (the faces of its bounding box), the relation matrix in 3D (1 same part, -1 orthogonal, the distance [m]
between parallel face planes, 0 self) and the axis of every parallel pair. :func:`tensors_from_assembly3d` adds
the geometry in the robot base frame, in SI units (read with ``FeatureConfig(level="frames3d")``):

* per part ``[radius, x, y, z]`` [m] of the bounding-box centre and the rotation matrix (9, row-major)
  (:func:`asp_gym.envs.observation3d.part_pose_m`, as ``AssemblySeq3D-v0`` observes it);
* per surface the outward normal (3) and the face centre (3) [m];
* per surface pair ``[touching, overlap_a, overlap_b]``: parallel faces of different parts, their rectangles'
  overlap [m] along the plane's two axes (x, y, z order) and whether the two faces touch (opposite normals in
  one plane, positive overlap);
* per part whether it rests on the table top (``Assembly3D.on_table``);
* the stability facts (:func:`asp_gym.stability.stability_facts`, pure geometry, no simulator) from which
  :func:`state_status` gives each state's per-part ``[stable, held]`` flags.

This module names the level's pieces in one place; each is defined where its job is: :func:`tensors_from_assembly3d`
in :mod:`agents.assembly_tensors` (beside the flat level's constructors), :func:`surface_pose_3d_m` and
:func:`surface_contact_3d_m` in :mod:`agents.surface_inputs3d`, :func:`state_status` in :mod:`agents.state_inputs`
(beside the flat level's assembled-flags).
"""

from agents.assembly_tensors import tensors_from_assembly3d
from agents.state_inputs import state_status
from agents.surface_inputs3d import surface_contact_3d_m, surface_pose_3d_m

__all__ = ["tensors_from_assembly3d", "surface_pose_3d_m", "surface_contact_3d_m", "state_status"]
