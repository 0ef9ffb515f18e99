"""Plan strips: one picture per step of a placement sequence, side by side, each showing the state after that
step (placed parts solid, the others as ghosts; on the 3D level the parts of held clusters green and their
holders translucent, :mod:`asp_gym.sim.render3d`), titled with the step, the part placed and what is held.

* :func:`render_plan_strip` -> the panels as RGB frames;
* :func:`save_plan_strip_png` -> the panels in rows, part numbers written on them, as one PNG.

Flat and 3D assemblies alike (through :class:`asp_gym.sim.render.SceneRenderer`). Needs an offscreen GL
backend (``MUJOCO_GL=egl``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from asp_gym.sim.animation3d import check_sequence
from asp_gym.sim.gif_writer import parse_sequence
from asp_gym.sim.highlight import (
    check_frame_size,
    check_png_path,
    label_points_m,
    picture_camera,
    project_points,
)
from asp_gym.sim.render import SceneRenderer
from asp_gym.sim.robot import RobotSpec, get_robot

__all__ = ["render_plan_strip", "save_plan_strip_png", "step_titles"]


def _is_3d(assembly: Any) -> bool:
    return getattr(assembly, "level", "flat") == "frames3d"


def _stability(assembly: Any, table: Any) -> Any:
    if not _is_3d(assembly):
        return None
    if table is not None:
        return table.stability
    from asp_gym.stability import stability_facts

    return stability_facts(assembly)


def step_titles(assembly: Any, sequence: Iterable[int], table: Any = None) -> list[str]:
    """The panel titles: ``"<step>. part <a>"``, with ``", held <parts>"`` on the 3D level when the state
    after the step has held parts (:meth:`asp_gym.stability.StabilityFacts.held_parts`)."""
    stability = _stability(assembly, table)
    out, state = [], 0
    for t, a in enumerate(parse_sequence(sequence)):
        state |= 1 << a
        title = f"{t + 1}. part {a}"
        held = stability.held_parts(state) if stability is not None else 0
        if held:
            title += f", held {[i for i in range(assembly.num_parts) if (held >> i) & 1]}"
        out.append(title)
    return out


def render_plan_strip(
    assembly: Any,
    sequence: Iterable[int],
    *,
    robot: RobotSpec | str | None = None,
    table: Any = None,
    arm_q: np.ndarray | None = None,
    height: int = 240,
    width: int = 320,
    camera: mujoco.MjvCamera | None = None,
) -> list[np.ndarray]:
    """One RGB frame (H, W, 3) uint8 per step of ``sequence``: the state after that step.

    :param assembly: a flat or 3D assembly.
    :param sequence: part indices in placement order (a complete order or a prefix of one).
    :param robot: robot spec or name (None: ``"iiwa7"``).
    :param table: the assembly's validity table (flat or 3D): every step is checked against it first, and a 3D
        table's ``stability`` facts colour the held parts (default: the assembly's own facts; nothing checked).
    :param arm_q: the arm pose in every panel (7 or 9 joints); default :func:`asp_gym.sim.view.parked_arm`.
    :param height, width: panel size [px] (at most 960 x 1280).
    :param camera: the panels' camera; default :func:`asp_gym.sim.highlight.picture_camera`.
    :raises ValueError: for a step that is not an unplaced part (or, with a table, not valid in its state), a
        table of another size, or a panel size out of range, before anything is rendered.
    """
    from asp_gym.sim.view import parked_arm

    check_frame_size(height, width)
    seq = parse_sequence(sequence)
    check_sequence(assembly, seq, table)
    spec = get_robot(robot)
    q = parked_arm(assembly, spec) if arm_q is None else np.asarray(arm_q, dtype=float)
    cam = camera if camera is not None else picture_camera(assembly, spec, aspect=width / height)
    stability = _stability(assembly, table)
    r = SceneRenderer(spec, height=int(height), width=int(width))
    try:
        frames, state = [], 0
        for a in seq:
            state |= 1 << a
            frames.append(r.render(assembly, state, q, camera=cam, stability=stability))
        return frames
    finally:
        r.close()


def save_plan_strip_png(
    path: str | os.PathLike,
    assembly: Any,
    sequence: Iterable[int],
    *,
    robot: RobotSpec | str | None = None,
    table: Any = None,
    arm_q: np.ndarray | None = None,
    height: int = 240,
    width: int = 320,
    columns: int = 4,
    labels: bool = True,
) -> Path:
    """Render :func:`render_plan_strip` and write its panels, ``columns`` to a row, each under its
    :func:`step_titles` title, as one PNG (written atomically, its directory created if missing).

    :param labels: write each part's number on it (at its top centre) in every panel.
    :param columns: panels per row (>= 1).
    :param robot, table, arm_q, height, width: as for :func:`render_plan_strip`.
    :raises asp_gym.errors.OutputPathError: for a bad path (:func:`asp_gym.sim.highlight.check_png_path`),
        checked before rendering.
    """
    out = check_png_path(path)
    if isinstance(columns, bool) or not isinstance(columns, int) or columns < 1:
        raise ValueError(f"columns must be a positive integer, got {columns!r}")
    spec = get_robot(robot)
    cam = picture_camera(assembly, spec, aspect=width / height)
    frames = render_plan_strip(assembly, sequence, robot=spec, table=table, arm_q=arm_q, height=height,
                               width=width, camera=cam)
    titles = step_titles(assembly, sequence, table)
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    dpi, head = 100, 20
    cols = min(columns, len(frames))
    rows = math.ceil(len(frames) / cols)
    fw, fh = cols * width, rows * (height + head)
    fig = Figure(figsize=(fw / dpi, fh / dpi), dpi=dpi)
    px = project_points(cam, label_points_m(assembly), height, width) if labels else None
    for k, (frame, title) in enumerate(zip(frames, titles, strict=True)):
        r, c = divmod(k, cols)
        ax = fig.add_axes((c * width / fw, 1 - ((r + 1) * (height + head) - 0) / fh, width / fw, height / fh))
        ax.imshow(frame)
        ax.set_axis_off()
        ax.set_title(title, fontsize=8, family="monospace", pad=3)
        for i, (x, y) in enumerate(px if px is not None else ()):
            if np.isfinite(x) and 0 <= x < width and 0 <= y < height:
                ax.text(x, y, str(i), ha="center", va="center", fontsize=7, fontweight="bold",
                        bbox={"boxstyle": "round,pad=0.12", "facecolor": "white", "alpha": 0.75, "linewidth": 0})
    from asp_gym.files import atomic_path

    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    return Path(out)
