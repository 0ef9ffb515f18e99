"""Grasps and motions of the 3D level: how the tool holds a part in any of the 24 orientations, and the poses
of one placement (transit, approach, release, retreat).

A *grasp* (:class:`Grasp3D`) is an approach side, a closing axis, an offset and a tool yaw:

* the approach side is ``"top"`` (a top-down descent, tool z = world -z) or a horizontal slide-in from
  ``"+x"``, ``"-x"``, ``"+y"``, ``"-y"`` (the tool comes from that side: from ``"+x"`` its z axis is world -x);
* the closing axis is a world axis at right angles to the approach, across the part's 20 mm section where the
  part allows (the smallest extent that fits the gripper; ties: a horizontal axis, then the lower index). For the
  angle bracket it is the axis of its lateral faces (local y) when that is at right angles to the approach;
* the offset is along the remaining axis: ``0`` and, for parts longer than 40 mm along it,
  ``+-max(L / 2 - 30, 20)`` mm (the flat level's offsets);
* two tool yaws: the closing direction is +axis or -axis (``flip``), i.e. the tool turned by 180 degrees about
  its approach axis (the arm's joint 7 range makes the two different IK problems).

At the target pose the tool-centre point is ``TCP_DEPTH_MM`` inside the part's bounding box from the face the
tool comes through (the 14 mm pads then cover 1 .. 15 mm of the part), centred on the part along the closing
axis and at the offset along the third axis. The motion of a placement:

1. *transit*: joint-space straight line from :data:`HOME_3D_DEG` to the pre-place pose (sampled by the
   checker, :mod:`asp_gym.sim.checker3d`), holding the part;
2. *approach*: tool poses ``APPROACH_MM`` back from the target along the approach axis, holding the part;
3. *release*: at the target the fingers open by ``RELEASE_MM`` per side in ``len(RELEASE_MM)`` steps;
4. *retreat*: the approach poses in reverse with the fingers open and no part.

Everything here is a pure function of the part's geometry (:class:`PartPose`), so a motion is fixed per
(part, grasp): what makes the cached table exact.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = [
    "PartPose",
    "Grasp3D",
    "grasps_for",
    "grasp_frame",
    "held_boxes_tool",
    "straight_targets",
    "finger_openings_m",
    "APPROACH_MM",
    "RELEASE_MM",
    "TCP_DEPTH_MM",
    "SIDES",
    "HOME_3D_DEG",
    "BRACKET_TYPE",
]

APPROACH_MM = (150.0, 80.0, 40.0, 15.0, 5.0, 0.0)
"""Distances of the approach poses back from the target along the approach axis [mm] (the flat level's
descent offsets). Parts and finger pads are prisms along the approach axis, so an overlap only deepens as the
tool advances and shows at the last poses; the far poses check the arm links."""

RELEASE_MM = (1.5, 3.0)
"""Extra opening of each finger during the release, per step [mm] (3 mm per side in the end)."""

TCP_DEPTH_MM = 8.0
"""Depth of the tcp inside the part's bounding box, from the face the tool comes through [mm]."""

HOME_3D_DEG = (0.0, -30.0, 0.0, -90.0, 0.0, 60.0, 0.0)
"""The 3D level's home pose [deg]: the arm raised above the workspace (tcp at (0.40, 0, 0.74) m for the iiwa 7,
pointing out and down), clear of every part (tops <= 400 mm) and holder (<= 650 mm). The MJCF's ``home``
keyframe puts the tcp 0.20 m above the table, inside the frames this level builds."""

SIDES: tuple[str, ...] = ("top", "+x", "-x", "+y", "-y")
"""Approach sides, in variant order."""

BRACKET_TYPE = 2
"""``PartType.ANGLE_BRACKET``: its grasp closes across its lateral faces."""

_SIDE_AXIS = {"top": (2, -1.0), "+x": (0, -1.0), "-x": (0, 1.0), "+y": (1, -1.0), "-y": (1, 1.0)}
# side -> (world axis of the tool's z, its sign): from "+x" the tool points along -x.


@dataclass(frozen=True)
class PartPose:
    """The geometry of one placed part that grasps and collisions need (millimetres, world frame).

    :param type: part-type code (``PartType``; 2 = angle bracket).
    :param box_mm: bounding box ``(x0, x1, y0, y1, z0, z1)``.
    :param boxes_mm: collision boxes, each ``(x0, x1, y0, y1, z0, z1)`` (the bracket: its L, two boxes).
    :param local_y_axis: world axis index (0, 1, 2) of the part's local y axis (the bracket's lateral faces).
    """

    type: int
    box_mm: tuple[float, float, float, float, float, float]
    boxes_mm: tuple[tuple[float, float, float, float, float, float], ...]
    local_y_axis: int

    @classmethod
    def of(cls, part) -> PartPose:
        """From an ``asp_gym.assembly3d.Part3D`` (its ``type``, ``box_mm``, ``collision_boxes_mm`` and
        ``orientation.matrix``)."""
        col_y = np.asarray(part.orientation.matrix)[:, 1]
        return cls(int(part.type), tuple(float(v) for v in part.box_mm),
                   tuple(tuple(float(v) for v in b) for b in part.collision_boxes_mm), int(np.argmax(np.abs(col_y))))

    @property
    def extents_mm(self) -> np.ndarray:
        b = self.box_mm
        return np.array([b[1] - b[0], b[3] - b[2], b[5] - b[4]])

    @property
    def centre_mm(self) -> np.ndarray:
        b = self.box_mm
        return np.array([b[0] + b[1], b[2] + b[3], b[4] + b[5]]) / 2.0


@dataclass(frozen=True)
class Grasp3D:
    """One way to hold and place a part.

    :param name: label, e.g. ``"+x/c1+0/flip"`` (side / closing axis and offset / yaw).
    :param side: approach side, one of :data:`SIDES`.
    :param closing_axis: world axis (0, 1, 2) the fingers close along.
    :param offset_mm: grasp centre along the third axis, from the part's centre [mm].
    :param flip: tool turned by 180 degrees about its approach axis (closing direction = -axis).
    """

    name: str
    side: str
    closing_axis: int
    offset_mm: float
    flip: bool


def _closing_axis(pose: PartPose, approach_axis: int, max_opening_mm: float) -> int | None:
    if pose.type == BRACKET_TYPE:
        return None if pose.local_y_axis == approach_axis else pose.local_y_axis
    ext = pose.extents_mm
    cands = [a for a in range(3) if a != approach_axis and ext[a] <= max_opening_mm - 5.0]
    if not cands:
        return None
    return min(cands, key=lambda a: (ext[a], a == 2, a))


def grasps_for(pose: PartPose, max_opening_mm: float = 85.0) -> tuple[Grasp3D, ...]:
    """The grasps of a part in its pose, for a gripper with the given stroke [mm] (order: side, offset, yaw)."""
    out = []
    for side in SIDES:
        axis = _SIDE_AXIS[side][0]
        c = _closing_axis(pose, axis, max_opening_mm)
        if c is None:
            continue
        third = 3 - axis - c
        length = float(pose.extents_mm[third])
        o = max(length / 2.0 - 30.0, 20.0)
        offsets = (0.0,) if length <= 40.0 else (-o, 0.0, o)
        for off in offsets:
            for flip in (False, True):
                out.append(Grasp3D(f"{side}/c{c}{off:+.0f}" + ("/flip" if flip else ""), side, c, off, flip))
    return tuple(out)


@lru_cache(maxsize=65536)
def grasp_frame(pose: PartPose, g: Grasp3D) -> tuple[np.ndarray, np.ndarray]:
    """World tcp position at the target [m] ``(3,)`` and the tool rotation ``(3, 3)`` (columns = tcp x, y, z).
    Cached: treat the arrays as read-only."""
    axis, sign = _SIDE_AXIS[g.side]
    z = np.zeros(3)
    z[axis] = sign
    y = np.zeros(3)
    y[g.closing_axis] = -1.0 if g.flip else 1.0
    x = np.array([y[1] * z[2] - y[2] * z[1], y[2] * z[0] - y[0] * z[2], y[0] * z[1] - y[1] * z[0]])  # y x z
    R = np.column_stack([x, y, z])
    b = pose.box_mm
    p = pose.centre_mm
    # the tool moves along +z: it comes through the face at the low end of z (high end of the world axis if
    # sign < 0)
    p[axis] = (b[2 * axis + 1] - TCP_DEPTH_MM) if sign < 0 else (b[2 * axis] + TCP_DEPTH_MM)
    p[3 - axis - g.closing_axis] += g.offset_mm
    p = p / 1000.0
    p.setflags(write=False)
    R.setflags(write=False)
    return p, R


def straight_targets(pose: PartPose, g: Grasp3D) -> tuple[np.ndarray, np.ndarray]:
    """World tcp positions ``(len(APPROACH_MM), 3)`` [m] of the approach poses and the tool rotation."""
    p, R = grasp_frame(pose, g)
    back = np.asarray(APPROACH_MM)[:, None] / 1000.0
    return p[None, :] - back * R[:, 2][None, :], R


def finger_openings_m(pose: PartPose, g: Grasp3D) -> tuple[float, tuple[float, ...]]:
    """Slide-joint value of each finger while holding (half the part's extent along the closing axis) and at
    each release step [m]."""
    hold = float(pose.extents_mm[g.closing_axis]) / 2000.0
    return hold, tuple(hold + r / 1000.0 for r in RELEASE_MM)


@lru_cache(maxsize=65536)
def held_boxes_tool(pose: PartPose, g: Grasp3D, shrink_mm: float) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """The held part's collision boxes in the tool frame: ``(centre (3,), half-sizes (3,))`` [m] each, shrunk by
    ``shrink_mm`` per side. The tool rotation is a signed permutation, so the boxes stay axis-aligned. Cached: treat
    the arrays as read-only."""
    p, R = grasp_frame(pose, g)
    out = []
    for bx in pose.boxes_mm:
        lo, hi = np.array(bx[0::2]) / 1000.0, np.array(bx[1::2]) / 1000.0
        centre = R.T @ ((lo + hi) / 2.0 - p)
        half = np.abs(R.T) @ ((hi - lo) / 2.0) - shrink_mm / 1000.0
        centre.setflags(write=False)
        half.setflags(write=False)
        out.append((centre, half))
    return tuple(out)
