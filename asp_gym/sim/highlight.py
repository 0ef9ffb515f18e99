"""Pictures that point at parts: an assembly scene with chosen parts recoloured, their numbers written
on top, a title and a legend (the picture of :meth:`experts.InfeasibilityExplanation.save_png`).

* :func:`render_highlight` -> an RGB frame: placed parts solid, the others as ghosts, and the parts of
  ``colors`` in their colour (placed ones solid, unplaced ones as tinted ghosts);
* :func:`highlight_camera` -> a free camera that looks down on the assembly from beyond it;
* :func:`parked_arm` -> an arm pose that keeps the arm out of the picture;
* :func:`project_points` -> pixel positions of world points in a frame rendered with a free camera;
* :func:`save_highlight_png` -> the frame with part numbers, title and legend, written atomically.

A 3D assembly (``assembly.level == "frames3d"``) is drawn by :mod:`asp_gym.sim.render3d` (its held parts green,
their holders translucent, under the colours given) and framed by :func:`picture_camera`.

Needs an offscreen GL backend (``MUJOCO_GL=egl``).
"""

from __future__ import annotations

import math
import os
import textwrap
from collections.abc import Iterable, Mapping
from pathlib import Path

import mujoco
import numpy as np

from asp_gym.assembly import Assembly
from asp_gym.parts import PART_DIMS
from asp_gym.sim.robot import RobotSpec, get_robot
from asp_gym.sim.scene import build_scene, scene_template
from asp_gym.sim.view import framing_camera, parked_arm

__all__ = ["HIGHLIGHT_RGBA", "highlight_camera", "parked_arm", "project_points", "render_highlight",
           "save_highlight_png", "check_png_path", "check_frame_size", "picture_camera", "label_points_m"]

Color = tuple[float, float, float, float]

HIGHLIGHT_RGBA: dict[str, Color] = {
    "blocked": (0.86, 0.10, 0.12, 0.85),
    "unsupported": (0.55, 0.22, 0.85, 0.85),
    "unreachable": (0.95, 0.20, 0.65, 0.85),
    "blocker": (1.0, 0.88, 0.0, 1.0),
    "unstable": (0.0, 0.55, 0.58, 0.85),
    "over_hold_budget": (0.10, 0.78, 0.32, 0.85),
    "holder_blocks": (0.50, 0.30, 0.08, 0.85),
}
"""Colours of the roles a part plays in an explanation (RGBA; unplaced parts are drawn with this alpha); the
last three are the 3D level's reasons (``over_hold_budget`` in the held parts' green,
:data:`asp_gym.sim.render3d.HELD_RGBA`)."""

CAMERA_ELEVATION_DEG = -58.0
"""Steep enough that no part hides another, low enough that the heights still read."""

CAMERA_AZIMUTH_OFFSET_DEG = 200.0
"""View direction relative to the robot-base -> assembly direction [deg]: from beyond the assembly,
a little from the side, towards the robot base."""

MIN_VIEW_M = 0.15
"""The view covers at least a square of this side around the assembly's centre on the table [m]."""

_FOVY_DEG = 45.0  # MuJoCo's default free-camera field of view, kept by the scene templates
_MAX_FRAME_PX = (960, 1280)  # (height, width) of the scene's offscreen buffer (scene_template)


def check_png_path(path: str | os.PathLike, inputs: Iterable[str | os.PathLike | None] = ()) -> str:
    """``path`` as a string if a PNG can be written there (:func:`asp_gym.files.check_output_file`: ends in
    ``.png``, not a directory, not one of ``inputs`` nor inside an input directory, its directory exists or
    can be created, writable); nothing is created.

    :raises asp_gym.errors.OutputPathError: naming the path and what to change (a ``ValueError``).
    """
    from asp_gym.files import check_output_file

    return os.fspath(check_output_file(path, "picture", suffixes=(".png",), inputs=inputs))


def check_frame_size(height: int, width: int) -> None:
    """Raise ValueError unless a frame of ``height`` x ``width`` px fits the offscreen buffer."""
    if not (16 <= int(height) <= _MAX_FRAME_PX[0] and 16 <= int(width) <= _MAX_FRAME_PX[1]):
        raise ValueError(f"frame size {width}x{height} px must be within 16x16 .. {_MAX_FRAME_PX[1]}x{_MAX_FRAME_PX[0]}")


def _part_corners(assembly: Assembly) -> np.ndarray:
    pts = []
    for p in assembly.parts:
        x0, x1, y0, y1 = (v / 1000.0 for v in p.footprint_mm)
        top = PART_DIMS[p.type].height_mm / 1000.0
        pts += [(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (0.0, top)]
    return np.array(pts)


def highlight_camera(assembly: Assembly, robot: RobotSpec | str | None = None, *, aspect: float = 4 / 3,
                     margin: float = 1.1) -> mujoco.MjvCamera:
    """A free camera that looks down on ``assembly`` from beyond it (the robot base behind it), keeping
    every part and at least a :data:`MIN_VIEW_M` square around the assembly's centre in view.

    :param aspect: frame width / height.
    :param margin: distance factor (> 1 leaves a border).
    """
    spec = get_robot(robot)
    pts = _part_corners(assembly)
    cx, cy = pts[:, 0].mean(), pts[:, 1].mean()
    h = MIN_VIEW_M / 2
    pts = np.vstack([pts, [(cx + dx, cy + dy, 0.0) for dx in (-h, h) for dy in (-h, h)]])
    bx, by = float(spec.base_pos_m[0]), float(spec.base_pos_m[1])
    towards = math.degrees(math.atan2(cy - by, cx - bx))
    return framing_camera(pts, azimuth_deg=towards + CAMERA_AZIMUTH_OFFSET_DEG, elevation_deg=CAMERA_ELEVATION_DEG,
                          aspect=aspect, margin=margin)


def picture_camera(assembly, robot: RobotSpec | str | None = None, *, aspect: float = 4 / 3) -> mujoco.MjvCamera:
    """The camera of a picture of ``assembly``: :func:`highlight_camera` (flat) or
    :func:`asp_gym.sim.render3d.frames_camera` (3D: oblique, from the front side)."""
    if getattr(assembly, "level", "flat") == "frames3d":
        from asp_gym.sim.render3d import frames_camera

        return frames_camera(assembly, robot, aspect=aspect)
    return highlight_camera(assembly, robot, aspect=aspect)


def label_points_m(assembly) -> np.ndarray:
    """Where part numbers are written (N, 3) [m]: the centre of each part's top (3D: of its bounding box)."""
    if getattr(assembly, "level", "flat") == "frames3d":
        from asp_gym.sim.render3d import part_top_centres_m

        return part_top_centres_m(assembly)
    return np.array([(p.x_mm / 1000.0, p.y_mm / 1000.0, PART_DIMS[p.type].height_mm / 1000.0)
                     for p in assembly.parts])


def project_points(camera: mujoco.MjvCamera, points_m: np.ndarray, height: int, width: int,
                   fovy_deg: float = _FOVY_DEG) -> np.ndarray:
    """Pixel positions ``(column, row)`` (N, 2) of world points ``points_m`` (N, 3) [m] in a frame of
    ``height`` x ``width`` px rendered with the free camera ``camera`` (a pinhole looking from
    ``lookat - distance * forward``, MuJoCo's free-camera model). Points behind the camera give NaN."""
    pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
    az, el = math.radians(camera.azimuth), math.radians(camera.elevation)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    right = np.cross(forward, up)
    eye = np.asarray(camera.lookat, dtype=float) - camera.distance * forward
    rel = pts - eye
    depth = rel @ forward
    f = (height / 2) / math.tan(math.radians(fovy_deg) / 2)  # focal length [px]
    with np.errstate(divide="ignore", invalid="ignore"):
        col = width / 2 + f * (rel @ right) / depth
        row = height / 2 - f * (rel @ up) / depth
    out = np.stack([col, row], axis=1)
    out[depth <= 0] = np.nan
    return out


def _shade(rgba, factor: float) -> list[float]:
    return [rgba[0] * factor, rgba[1] * factor, rgba[2] * factor, rgba[3]]


def render_highlight(
    assembly: Assembly,
    state: int,
    colors: Mapping[int, Color],
    *,
    robot: RobotSpec | str | None = None,
    arm_q: np.ndarray | None = None,
    height: int = 480,
    width: int = 640,
    camera: mujoco.MjvCamera | None = None,
) -> np.ndarray:
    """An RGB frame (H, W, 3) uint8 of ``assembly`` in ``state`` with some parts recoloured.

    :param assembly: the assembly.
    :param state: bitmask of placed parts (drawn solid; the others as translucent blue ghosts).
    :param colors: ``{part: (r, g, b, a)}``: a placed part is drawn solid in that colour, an unplaced
        one as a ghost of that colour and alpha.
    :param robot: robot spec or name (None: ``"iiwa7"``).
    :param arm_q: 7 arm joints [rad], optionally + 2 finger joints [m]; default :func:`parked_arm`.
    :param height, width: frame size [px] (at most 960 x 1280).
    :param camera: a free camera; default :func:`highlight_camera`.
    :raises ValueError: for a part index outside the assembly or a frame size out of range.
    """
    check_frame_size(height, width)
    n = assembly.num_parts
    for i in colors:
        if not 0 <= int(i) < n:
            raise ValueError(f"colors: part {i} is not a part of the {n}-part assembly")
    spec = get_robot(robot)
    if getattr(assembly, "level", "flat") == "frames3d":
        return _render_frame_highlight(assembly, state, colors, spec, arm_q, height, width, camera)
    scene = build_scene(scene_template(spec, held=[], visual=True), assembly, ghosts=True)
    m, d = scene.model, scene.data
    for g in range(m.ngeom):
        name = m.geom(g).name
        if not (name.startswith("part") and ("_vis" in name or "_ghost" in name)):
            continue
        i = int(name[4:].split("_")[0])
        placed = bool((state >> i) & 1)
        ghost = "_ghost" in name
        if ghost == placed:  # the ghost of a placed part, the solid of an unplaced one
            m.geom_rgba[g, 3] = 0.0
        elif i in colors:
            m.geom_rgba[g] = _shade(colors[i], 0.55 if name.endswith("_slot") else 1.0)
    if m.nkey:
        d.qpos[:] = m.key_qpos[0]
    q = parked_arm(assembly, spec) if arm_q is None else np.asarray(arm_q, dtype=float)
    d.qpos[scene.arm_qpos] = q[:7]
    if q.shape[0] >= 9:
        d.qpos[scene.finger_qpos] = q[7:9]
    mujoco.mj_forward(m, d)
    if camera is None:
        camera = highlight_camera(assembly, spec, aspect=width / height)
    renderer = mujoco.Renderer(m, int(height), int(width))
    try:
        renderer.update_scene(d, camera=camera)
        return renderer.render().copy()
    finally:
        renderer.close()


def _render_frame_highlight(assembly, state: int, colors: Mapping[int, Color], spec: RobotSpec,
                            arm_q: np.ndarray | None, height: int, width: int,
                            camera: mujoco.MjvCamera | None) -> np.ndarray:
    """:func:`render_highlight` of a 3D assembly (through :class:`asp_gym.sim.render.SceneRenderer`)."""
    from asp_gym.sim.render import SceneRenderer

    r = SceneRenderer(spec, height=int(height), width=int(width))
    try:
        cam = camera if camera is not None else picture_camera(assembly, spec, aspect=width / height)
        return r.render(assembly, state, arm_q, camera=cam, colors=colors)
    finally:
        r.close()


def save_highlight_png(
    path: str | os.PathLike,
    assembly: Assembly,
    state: int,
    colors: Mapping[int, Color],
    *,
    robot: RobotSpec | str | None = None,
    title: str = "",
    legend: Mapping[str, Color | str | None] | None = None,
    labels: bool = True,
    arm_q: np.ndarray | None = None,
    height: int = 480,
    width: int = 640,
) -> Path:
    """Render :func:`render_highlight` and write it as a PNG with part numbers, a title and a legend.

    :param path: output file (``.png``; written atomically, its directory created if missing).
    :param title: text above the frame (wrapped to the frame's width).
    :param legend: ``{label: colour}`` entries; the colour ``None`` stands for a solid placed part,
        ``"ghost"`` for an unplaced one.
    :param labels: write each part's number at its centre.
    :param arm_q, height, width: as for :func:`render_highlight`; ``robot`` likewise.
    :raises asp_gym.errors.OutputPathError: for a bad path (:func:`check_png_path`, checked before
        rendering).
    """
    out = check_png_path(path)
    spec = get_robot(robot)
    cam = picture_camera(assembly, spec, aspect=width / height)
    frame = render_highlight(assembly, state, colors, robot=spec, arm_q=arm_q, height=height, width=width,
                             camera=cam)
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    dpi = 100
    lines = textwrap.wrap(title, width=max(40, int(width / 9.0))) if title else []
    head_px = 16 * len(lines) + (10 if lines else 0)
    fig = Figure(figsize=(width / dpi, (height + head_px) / dpi), dpi=dpi)
    ax = fig.add_axes((0.0, 0.0, 1.0, height / (height + head_px)))
    ax.imshow(frame)
    ax.set_axis_off()
    if labels:
        for i, (c, r) in enumerate(project_points(cam, label_points_m(assembly), height, width)):
            if np.isfinite(c) and 0 <= c < width and 0 <= r < height:
                ax.text(c, r, str(i), ha="center", va="center", fontsize=9, fontweight="bold",
                        bbox={"boxstyle": "round,pad=0.15", "facecolor": "white", "alpha": 0.8, "linewidth": 0})
    if legend:
        handles = []
        for label, color in legend.items():
            if color is None:
                handles.append(Patch(facecolor=(0.6, 0.64, 0.7), label=label))
            elif color == "ghost":
                handles.append(Patch(facecolor=(0.35, 0.65, 1.0, 0.35), edgecolor=(0.35, 0.65, 1.0), label=label))
            else:
                handles.append(Patch(facecolor=tuple(color[:3]), label=label))
        ax.legend(handles=handles, loc="lower left", fontsize=7, framealpha=0.85)
    if lines:
        fig.text(0.01, 1.0 - 4 / (height + head_px), "\n".join(lines), ha="left", va="top", fontsize=9,
                 family="monospace")
    from asp_gym.files import atomic_path

    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    return Path(out)
