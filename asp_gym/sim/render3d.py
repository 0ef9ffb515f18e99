"""Pictures of the 3D level (``frames3d``): the visual scene of an :class:`~asp_gym.assembly3d.Assembly3D`,
its colouring per state, and a camera that frames it.

What a frame shows (the same conventions as the flat level's pictures, :mod:`asp_gym.sim.render`):

* placed parts solid in their type's colour (:data:`FRAME_PART_RGBA`), unplaced ones as translucent blue
  ghosts at their targets; every part at its world boxes (a profile or a post as its box with a darker slot
  line along each long face, the angle bracket as its L with a rib, turned by its orientation);
* the parts of held clusters (:meth:`asp_gym.stability.StabilityFacts.held_parts`) in :data:`HELD_RGBA`,
  and the holder of each held cluster (the part :meth:`~asp_gym.stability.StabilityFacts.holder_parts`
  grips) as a translucent :data:`HOLDER_RGBA` box, :func:`holder_box_mm` (the checker's holder volume,
  :mod:`asp_gym.sim.scene3d`).

:class:`asp_gym.sim.render.SceneRenderer` draws a 3D assembly through :func:`build_frame_scene` and
:func:`paint_frame_state` (it dispatches on ``assembly.level``); :func:`frames_camera` is its default
camera there, an oblique view from the front side of the frame, not from the top.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

from asp_gym.assembly3d import BRACKET_LEG_MM, Assembly3D, Part3D
from asp_gym.parts import PART_DIMS, PartType
from asp_gym.sim.robot import RobotSpec, get_robot
from asp_gym.sim.scene import PART_RGBA, ROBOT_PREFIX, SceneModel, SceneTemplate
from asp_gym.sim.scene3d import HOLDER_GROW_MM, HOLDER_HEIGHT_MM
from asp_gym.sim.view import framing_camera, parked_arm
from asp_gym.stability import StabilityFacts

__all__ = ["FRAME_PART_RGBA", "GHOST_RGBA", "HELD_RGBA", "HOLDER_RGBA",
           "FrameGeoms", "FrameView", "build_frame_scene", "paint_frame_state", "holder_box_mm", "frames_camera",
           "frame_corners_m", "part_top_centres_m"]

Color = tuple[float, float, float, float]

FRAME_PART_RGBA: dict[PartType, Color] = {
    **PART_RGBA,
    PartType.POST: (0.52, 0.57, 0.66, 1.0),
    PartType.MEDIUM_PROFILE: (0.64, 0.68, 0.75, 1.0),
}
"""Solid colour per part type (the flat level's three as :data:`asp_gym.sim.scene.PART_RGBA`)."""

GHOST_RGBA: Color = (0.35, 0.65, 1.0, 0.35)
"""Unplaced parts (as on the flat level)."""

HELD_RGBA: Color = (0.10, 0.78, 0.32, 1.0)
"""Placed parts of held clusters (a green that no part type, the table or the robot uses)."""

HOLDER_RGBA: Color = (0.10, 0.78, 0.32, 0.18)
"""The holder volume of a held cluster: translucent, in the held parts' hue."""

CAMERA_ELEVATION_DEG = -40.0
"""Oblique: low enough that the heights of posts and stacks read, high enough to see over the front row."""

CAMERA_AZIMUTH_OFFSET_DEG = 215.0
"""View direction relative to the robot-base -> assembly direction [deg]: from beyond the frame (the robot's
front side, where it works) and from the side, so that the parked arm does not hide the parts."""

MIN_VIEW_M = 0.2
"""The view covers at least a square of this side around the frame's centre on the table [m]."""

_SLOT_HALF_MM = 3.0  # half width of the darker slot line on each long face of a profile
_SLOT_DEPTH_MM = 0.2  # how far the slot line stands out of the face
_SLOT_SHADE = 0.5  # the slot line's colour: the part's, darker by this factor (as on the flat level)


def holder_box_mm(part: Part3D) -> tuple[float, float, float, float, float, float]:
    """The holder volume of ``part`` ``(x0, x1, y0, y1, z0, z1)`` [mm]: the footprint of its top face grown by
    :data:`asp_gym.sim.scene3d.HOLDER_GROW_MM` in x and y, from its top to
    :data:`~asp_gym.sim.scene3d.HOLDER_HEIGHT_MM` above it (the volume the checker tests motions against)."""
    x0, x1, y0, y1, _, z1 = part.box_mm
    g = HOLDER_GROW_MM
    return (x0 - g, x1 + g, y0 - g, y1 + g, z1, z1 + HOLDER_HEIGHT_MM)


def _visual_boxes(ptype: PartType) -> list[tuple[str, tuple[float, float, float], tuple[float, float, float], float]]:
    """``(suffix, centre, half sizes, shade)`` of a part's visual boxes in its local frame, relative to its box
    centre [mm]: the flat level's look (:func:`asp_gym.sim.scene._add_part_visual`) about the box centre."""
    d = PART_DIMS[ptype]
    hx, hy, hz = d.length_mm / 2, d.width_mm / 2, d.height_mm / 2
    if ptype == PartType.ANGLE_BRACKET:
        t = BRACKET_LEG_MM
        return [("_foot", (0.0, 0.0, -hz + t / 2), (hx, hy, t / 2), 1.0),
                ("_leg", (-hx + t / 2, 0.0, 0.0), (t / 2, hy, hz), 1.0),
                ("_rib", (-hx / 2, 0.0, -hz / 2), (hx / 2, 1.5, hz / 2), 1.0)]
    s, e = _SLOT_HALF_MM, _SLOT_DEPTH_MM
    out = [("", (0.0, 0.0, 0.0), (hx, hy, hz), 1.0)]
    for k, sign in (("z", 1), ("z", -1), ("y", 1), ("y", -1)):
        centre = (0.0, 0.0, sign * (hz + e)) if k == "z" else (0.0, sign * (hy + e), 0.0)
        half = (hx - 1.0, s, e) if k == "z" else (hx - 1.0, e, s)
        out.append((f"_slot{'p' if sign > 0 else 'm'}{k}", centre, half, _SLOT_SHADE))
    return out


def _world_box(part: Part3D, centre, half) -> tuple[list[float], list[float]]:
    """World centre and half sizes [m] of a local box of ``part`` (axis-aligned after any of the 24 turns)."""
    R = part.orientation.matrix.astype(float)
    c = np.array([part.x_mm, part.y_mm, part.z_mm]) + R @ np.asarray(centre, dtype=float)
    h = np.abs(R @ np.asarray(half, dtype=float))
    return list(c / 1000.0), list(h / 1000.0)


def _add_visual(body, prefix: str, part: Part3D, rgba) -> None:
    for suffix, centre, half, shade in _visual_boxes(part.type):
        pos, size = _world_box(part, centre, half)
        color = [rgba[0] * shade, rgba[1] * shade, rgba[2] * shade, rgba[3]]
        body.add_geom(name=prefix + suffix, type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=pos, contype=0,
                      conaffinity=0, group=1, rgba=color)


@dataclass
class FrameGeoms:
    """Geom ids of a frame scene: per part its solid visual geoms, its ghost geoms and its holder box; the
    compiled colours (``rgba`` (ngeom, 4)) that :func:`paint_frame_state` starts from, and each geom's shade
    (``shade`` (ngeom,): darker for slot lines, 1 otherwise) that a recolouring keeps."""

    solid: dict[int, list[int]]
    ghost: dict[int, list[int]]
    holder: dict[int, int]
    rgba: np.ndarray
    shade: np.ndarray


def _front_light_dir(assembly: Assembly3D, robot: RobotSpec) -> list[float]:
    """A light along the default camera's view (:data:`CAMERA_AZIMUTH_OFFSET_DEG`), 30 degrees down, so that the
    side faces of posts read (the template's two lights shine from above)."""
    cx = float(np.mean([p.x_mm for p in assembly.parts])) / 1000.0 - float(robot.base_pos_m[0])
    cy = float(np.mean([p.y_mm for p in assembly.parts])) / 1000.0 - float(robot.base_pos_m[1])
    az = math.atan2(cy, cx) + math.radians(CAMERA_AZIMUTH_OFFSET_DEG)
    el = math.radians(-30.0)
    return [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]


def build_frame_scene(template: SceneTemplate, assembly: Assembly3D) -> tuple[SceneModel, FrameGeoms]:
    """Compile the visual scene of ``assembly`` on a copy of a visual ``template``
    (:func:`asp_gym.sim.scene.scene_template` with ``visual=True``): every part solid (``part{i}_vis*``) and as
    a ghost (``part{i}_ghost*``), a holder box per part (``holder{i}``), a light from the front; nothing
    collides (pictures only)."""
    spec = template.spec.copy()
    wb = spec.worldbody
    wb.add_light(name="front", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, dir=_front_light_dir(assembly, template.robot),
                 diffuse=[0.3, 0.3, 0.3], castshadow=False)
    for i, p in enumerate(assembly.parts):
        _add_visual(wb, f"part{i}_vis", p, FRAME_PART_RGBA[p.type])
        _add_visual(wb, f"part{i}_ghost", p, GHOST_RGBA)
        x0, x1, y0, y1, z0, z1 = holder_box_mm(p)
        wb.add_geom(name=f"holder{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                    size=[(x1 - x0) / 2000, (y1 - y0) / 2000, (z1 - z0) / 2000],
                    pos=[(x1 + x0) / 2000, (y1 + y0) / 2000, (z1 + z0) / 2000], contype=0, conaffinity=0,
                    group=1, rgba=list(HOLDER_RGBA))
    model = spec.compile()
    robot = template.robot
    solid: dict[int, list[int]] = {i: [] for i in range(assembly.num_parts)}
    ghost: dict[int, list[int]] = {i: [] for i in range(assembly.num_parts)}
    holder: dict[int, int] = {}
    shade = np.ones(model.ngeom)
    for g in range(model.ngeom):
        name = model.geom(g).name
        if "_slot" in name:
            shade[g] = _SLOT_SHADE
        if name.startswith("holder"):
            holder[int(name[6:])] = g
        elif name.startswith("part"):
            i = int(name[4:].split("_")[0])
            (ghost if "_ghost" in name else solid)[i].append(g)
    jid = [model.joint(ROBOT_PREFIX + n).id for n in robot.arm_joints]
    fid = [model.joint(ROBOT_PREFIX + n).id for n in robot.finger_joints]
    scene = SceneModel(model=model, data=mujoco.MjData(model),
                       arm_qpos=np.array([model.jnt_qposadr[j] for j in jid]),
                       finger_qpos=np.array([model.jnt_qposadr[j] for j in fid]),
                       tcp_site=model.site(ROBOT_PREFIX + robot.tool_site).id, part_geoms={},
                       table_geom=model.geom("table").id)
    return scene, FrameGeoms(solid, ghost, holder, model.geom_rgba.copy(), shade)


def _tint(geoms: FrameGeoms, ids: list[int], rgba: Color) -> np.ndarray:
    """``rgba`` for the geoms ``ids``, each with its shade (slot lines darker)."""
    s = geoms.shade[ids][:, None]
    return np.hstack([s * np.asarray(rgba[:3], dtype=float), np.full((len(ids), 1), float(rgba[3]))])


def paint_frame_state(model: mujoco.MjModel, geoms: FrameGeoms, state: int, stability: StabilityFacts | None, *,
                      carried: int | None = None, colors: Mapping[int, Color] | None = None) -> None:
    """Set the colours of a :func:`build_frame_scene` model for ``state`` (bitmask of placed parts).

    :param stability: the assembly's stability facts; the parts of held clusters of ``state`` are drawn in
        :data:`HELD_RGBA` and the holders of ``state`` are shown. None: nothing is drawn as held.
    :param carried: an unplaced part drawn solid too (carried by the gripper; its ghost stays at the target).
    :param colors: ``{part: rgba}`` overriding a part's colour (placed: solid in it; unplaced: a ghost of it).
    """
    colors = dict(colors or {})
    held = stability.held_parts(state) if stability is not None else 0
    holders = stability.holder_parts(state) if stability is not None else 0
    model.geom_rgba[:] = geoms.rgba
    for i, solid in geoms.solid.items():
        placed = bool((state >> i) & 1)
        if placed or i == carried:
            color = colors.get(i, HELD_RGBA if (held >> i) & 1 else None)
            if color is not None:
                model.geom_rgba[solid] = _tint(geoms, solid, color)
        else:
            model.geom_rgba[solid, 3] = 0.0
        ghost = geoms.ghost[i]
        if placed:
            model.geom_rgba[ghost, 3] = 0.0
        elif i in colors:
            model.geom_rgba[ghost] = _tint(geoms, ghost, colors[i])
        model.geom_rgba[geoms.holder[i], 3] = HOLDER_RGBA[3] if (holders >> i) & 1 else 0.0


class FrameView:
    """The compiled visual scene of one 3D assembly and what :class:`asp_gym.sim.render.SceneRenderer` needs
    to draw it: :meth:`paint` per state, :meth:`camera` by default.

    :param template: a visual scene template (:func:`asp_gym.sim.scene.scene_template`, ``visual=True``).
    :param assembly: the 3D assembly; its stability facts (:func:`asp_gym.stability.stability_facts`) are
        the default of :meth:`paint`.
    """

    def __init__(self, template: SceneTemplate, assembly: Assembly3D) -> None:
        from asp_gym.stability import stability_facts

        self.assembly = assembly
        self.robot = template.robot
        self.scene, self.geoms = build_frame_scene(template, assembly)
        self.stability = stability_facts(assembly)

    def paint(self, state: int, stability: StabilityFacts | None = None, *, carried: int | None = None,
              colors: Mapping[int, Color] | None = None, arm_q: np.ndarray | None = None) -> np.ndarray:
        """Colour the scene for ``state`` (:func:`paint_frame_state`) and return the arm pose to draw:
        ``arm_q``, or by default :func:`asp_gym.sim.view.parked_arm` (the arm turned away from the frame).

        :param stability: whose held parts and holders to draw; default the assembly's own facts.
        :param carried, colors: as for :func:`paint_frame_state`.
        """
        paint_frame_state(self.scene.model, self.geoms, state, self.stability if stability is None else stability,
                          carried=carried, colors=colors)
        if arm_q is not None:
            return np.asarray(arm_q, dtype=float)
        return parked_arm(self.assembly, self.robot)

    def camera(self, aspect: float) -> mujoco.MjvCamera:
        """:func:`frames_camera` of the assembly for frames of width / height ``aspect``."""
        return frames_camera(self.assembly, self.robot, aspect=aspect)


def frame_corners_m(assembly: Assembly3D) -> np.ndarray:
    """The corners (8 N, 3) [m] of every part's bounding box."""
    pts = []
    for p in assembly.parts:
        x0, x1, y0, y1, z0, z1 = (v / 1000.0 for v in p.box_mm)
        pts += [(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]
    return np.array(pts)


def part_top_centres_m(assembly: Assembly3D) -> np.ndarray:
    """The centre of every part's bounding-box top face (N, 3) [m] (where part numbers are written)."""
    return np.array([(p.x_mm / 1000.0, p.y_mm / 1000.0, p.box_mm[5] / 1000.0) for p in assembly.parts])


def frames_camera(assembly: Assembly3D, robot: RobotSpec | str | None = None, *, aspect: float = 4 / 3,
                  margin: float = 1.1, extra_points_m: np.ndarray | None = None,
                  elevation_deg: float = CAMERA_ELEVATION_DEG) -> mujoco.MjvCamera:
    """An oblique free camera on a 3D frame, from its front side (:data:`CAMERA_AZIMUTH_OFFSET_DEG`,
    :data:`CAMERA_ELEVATION_DEG`), keeping every part's box, at least a :data:`MIN_VIEW_M` square around the
    frame's centre and ``extra_points_m`` (M, 3) [m] (e.g. where a carried part starts) in view.

    :param aspect: frame width / height.
    :param margin: distance factor (> 1 leaves a border).
    :param elevation_deg: camera elevation [deg] (negative looks down).
    """
    spec = get_robot(robot)
    pts = frame_corners_m(assembly)
    cx, cy = 0.5 * (pts[:, :2].min(axis=0) + pts[:, :2].max(axis=0))
    h = MIN_VIEW_M / 2
    pts = np.vstack([pts, [(cx + dx, cy + dy, 0.0) for dx in (-h, h) for dy in (-h, h)]])
    if extra_points_m is not None:
        pts = np.vstack([pts, np.asarray(extra_points_m, dtype=float).reshape(-1, 3)])
    bx, by = float(spec.base_pos_m[0]), float(spec.base_pos_m[1])
    towards = math.degrees(math.atan2(cy - by, cx - bx))
    return framing_camera(pts, azimuth_deg=towards + CAMERA_AZIMUTH_OFFSET_DEG, elevation_deg=elevation_deg,
                          aspect=aspect, margin=margin)
