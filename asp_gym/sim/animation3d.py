"""Animated GIFs of the 3D level (``frames3d``): each part of a sequence moves into its place, the placed parts
of held clusters drawn green with their holders (:mod:`asp_gym.sim.render3d`).

Two ways to move the arm, chosen by the ``checker`` argument:

* a 3D checker (an object with ``motion(assembly, part, k)`` -> joint path (M, 7 or 9) and
  ``final_configuration(assembly, part, k)`` -> joints at the placement, :class:`asp_gym.sim.checker3d.FramesChecker`):
  the arm follows the motion of the first grasp variant that is free in that state, ``frames_per_part`` frames
  sampled along it; the part moves rigidly with the tool-centre point up to the first pose of the path at the
  placement configuration (the release) and stays placed after it;
* no checker: the arm stays at ``arm_q`` (default :func:`asp_gym.sim.highlight.parked_arm`) and the part comes
  down from :data:`DROP_MM` above its target, ``frames_per_part`` frames, the last one with it placed.

A validity table (``table``, a :class:`asp_gym.core3d.FramesValidityTable`; by default ``checker.table`` when a
checker is given) is checked step by step before anything is rendered; without one the sequence is drawn as
given (its held parts still follow :mod:`asp_gym.stability`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from asp_gym.assembly3d import Assembly3D
from asp_gym.core import parts_from_state
from asp_gym.sim.animation import (
    RETRACT_FRAMES,
    _check_size,
    _parse_sequence,
    check_gif_path,
    gif_images,
    write_gif,
)
from asp_gym.sim.render import SceneRenderer
from asp_gym.sim.render3d import frames_camera
from asp_gym.sim.robot import RobotSpec, get_robot

__all__ = ["DROP_MM", "check_sequence", "render_frames_sequence", "render_frames_gif"]

DROP_MM = 150.0
"""Without a checker, a part comes down from this far above its target [mm] (the flat level's pre-place height)."""


def check_sequence(assembly: Assembly3D, seq: tuple[int, ...], table: Any) -> None:
    """Raise ValueError naming the first step of ``seq`` that is not an unplaced part of ``assembly`` or, with
    a validity ``table`` (flat or 3D: ``is_valid`` / ``reason``), not valid in its state (with the reason
    and its culprit parts)."""
    n, state = assembly.num_parts, 0
    if table is not None and table.num_parts != n:
        raise ValueError(f"validity table has {table.num_parts} parts, the assembly {n}")
    for t, a in enumerate(seq):
        after = f"after parts {list(parts_from_state(state))}" if state else "as the first placement"
        if not 0 <= a < n or (state >> a) & 1:
            raise ValueError(f"step {t} of the sequence (part {a}) is not an unplaced part of the {n}-part assembly "
                             f"{after}")
        if table is not None and not table.is_valid(state, a):
            reason, culprits = table.reason(state, a)
            raise ValueError(f"step {t} of the sequence (part {a}) is not valid {after}: {reason} "
                             f"(parts {list(culprits)})")
        state |= 1 << a


class _Tcp:
    """Forward kinematics of the tool-centre point on the robot of a renderer's scene."""

    def __init__(self, robot: RobotSpec) -> None:
        from asp_gym.sim.scene import ROBOT_PREFIX, scene_template

        self._model = scene_template(robot, held=[]).spec.compile()
        self._data = mujoco.MjData(self._model)
        self._arm = [self._model.jnt_qposadr[self._model.joint(ROBOT_PREFIX + j).id] for j in robot.arm_joints]
        self._site = self._model.site(ROBOT_PREFIX + robot.tool_site).id

    def pose(self, q: np.ndarray) -> np.ndarray:
        """The tcp's 4x4 world transform at arm joints ``q[:7]``."""
        self._data.qpos[self._arm] = np.asarray(q, dtype=float)[:7]
        mujoco.mj_kinematics(self._model, self._data)
        T = np.eye(4)
        T[:3, :3] = self._data.site_xmat[self._site].reshape(3, 3)
        T[:3, 3] = self._data.site_xpos[self._site]
        return T


def _motion_frames(r: SceneRenderer, assembly: Assembly3D, seq, table, checker, tcp: _Tcp, cam, stability,
                   frames_per_part: int):
    """Frames along the checker's motions: the part carried up to the release, placed after it."""
    state = 0
    for a in seq:
        k = table.free_variants(state, a)[0]
        path = np.asarray(checker.motion(assembly, a, k), dtype=float)
        q_place = np.asarray(checker.final_configuration(assembly, a, k), dtype=float)
        release = int(np.argmin(np.linalg.norm(path[:, :7] - q_place[:7], axis=1)))
        before = np.linspace(0, release, frames_per_part - RETRACT_FRAMES).round().astype(int)
        after = np.linspace(release, len(path) - 1, RETRACT_FRAMES + 1)[1:].round().astype(int)
        inv_place = np.linalg.inv(tcp.pose(q_place))
        for j in before:
            yield r.render(assembly, state, path[j], held=(a, tcp.pose(path[j]) @ inv_place), camera=cam,
                           stability=stability)
        state |= 1 << a
        for j in after:
            yield r.render(assembly, state, path[j], camera=cam, stability=stability)


def _drop_frames(r: SceneRenderer, assembly: Assembly3D, seq, arm_q, cam, stability, frames_per_part: int):
    """Frames of each part coming down from DROP_MM above its target, the arm fixed; the last one placed."""
    state = 0
    heights = DROP_MM * (1.0 - np.linspace(0.0, 1.0, frames_per_part)) ** 1.5
    for a in seq:
        for h in heights[:-1]:
            T = np.eye(4)
            T[2, 3] = h / 1000.0
            yield r.render(assembly, state, arm_q, held=(a, T), camera=cam, stability=stability)
        state |= 1 << a
        yield r.render(assembly, state, arm_q, camera=cam, stability=stability)


def _camera(assembly: Assembly3D, robot: RobotSpec, seq: tuple[int, ...], aspect: float) -> mujoco.MjvCamera:
    """:func:`frames_camera` that also keeps each moved part's box at :data:`DROP_MM` above its target in view."""
    extra = []
    for a in seq:
        x0, x1, y0, y1, _, z1 = (v / 1000.0 for v in assembly.parts[a].box_mm)
        extra += [(x, y, z1 + DROP_MM / 1000.0) for x in (x0, x1) for y in (y0, y1)]
    return frames_camera(assembly, robot, aspect=aspect, extra_points_m=np.array(extra), margin=1.08)


def _prepare(assembly: Assembly3D, sequence: Iterable[int], robot, width: int, height: int, frames_per_part: int,
             table: Any, checker: Any, arm_q: np.ndarray | None
             ) -> tuple[SceneRenderer, Iterator[np.ndarray], Callable[[], np.ndarray], int]:
    """Check the arguments and the steps, then: the renderer (the caller closes it), the frames (lazy), a
    function rendering the finished state, and the number of frames."""
    seq = _parse_sequence(sequence)
    _check_size(width, height, frames_per_part)
    spec = get_robot(robot if checker is None else getattr(checker, "robot", robot))
    if table is None and checker is not None:
        table = checker.table(assembly)
    check_sequence(assembly, seq, table)
    stability = getattr(table, "stability", None)
    fpp = int(frames_per_part)
    r = SceneRenderer(spec, height=int(height), width=int(width), antialias=False, sites=False)
    cam = _camera(assembly, spec, seq, width / height)
    if checker is not None:
        frames = _motion_frames(r, assembly, seq, table, checker, _Tcp(spec), cam, stability, fpp)
    else:
        frames = _drop_frames(r, assembly, seq, arm_q, cam, stability, fpp)
    full = sum(1 << a for a in seq)
    return r, frames, lambda: r.render(assembly, full, arm_q, camera=cam, stability=stability), fpp * len(seq)


def render_frames_sequence(
    assembly: Assembly3D,
    sequence: Iterable[int],
    *,
    robot: RobotSpec | str | None = None,
    width: int = 480,
    height: int = 360,
    frames_per_part: int = 12,
    table: Any = None,
    checker: Any = None,
    arm_q: np.ndarray | None = None,
) -> list[np.ndarray]:
    """The frames (H, W, 3) uint8 of :func:`render_frames_gif`, ``frames_per_part`` per part of ``sequence``
    (same arguments and errors; nothing is written)."""
    r, frames, _, _ = _prepare(assembly, sequence, robot, width, height, frames_per_part, table, checker, arm_q)
    try:
        return list(frames)
    finally:
        r.close()


def render_frames_gif(
    assembly: Assembly3D,
    sequence: Iterable[int],
    path: str | os.PathLike,
    *,
    robot: RobotSpec | str | None = None,
    width: int = 480,
    height: int = 360,
    frames_per_part: int = 12,
    fps: float = 8.0,
    table: Any = None,
    checker: Any = None,
    arm_q: np.ndarray | None = None,
    progress: bool = False,
) -> Path:
    """Write an animated GIF of the parts of the 3D ``assembly`` placed in the order ``sequence``: per part
    ``frames_per_part`` frames (see the module docstring for the two kinds of motion), the last frame (every
    part of ``sequence`` placed) held 1.5 s; consecutive identical frames, if any, are merged by the encoder.

    :param assembly: the 3D assembly.
    :param sequence: part indices in placement order (a complete order or a prefix of one).
    :param path: output file, ending in ``.gif``, written atomically (its directory created if missing).
    :param robot: robot spec or name (default ``"iiwa7"``; a checker's own robot wins).
    :param width, height: frame size [px].
    :param frames_per_part: frames per placed part (>= 4).
    :param fps: frames per second (at most 50).
    :param table: the assembly's :class:`~asp_gym.core3d.FramesValidityTable` (its ``stability`` facts colour
        the held parts); default ``checker.table(assembly)`` with a checker, else none (nothing checked).
    :param checker: a 3D checker whose motions are animated (see the module docstring); default none.
    :param arm_q: the fixed arm pose without a checker (7 or 9 joints); default the parked arm.
    :param progress: a tqdm progress bar of the rendered frames (on stderr).
    :raises ValueError: for a bad path, size, frame count or fps, or a step that is not an unplaced part or
        (with a table) not valid in its state, before anything is rendered or written.
    """
    out = check_gif_path(path)
    if not (0.0 < float(fps) <= 50.0):
        raise ValueError(f"fps must be in (0, 50], got {fps}")
    r, frames, finished, total = _prepare(assembly, sequence, robot, width, height, frames_per_part, table, checker,
                                          arm_q)
    try:
        from tqdm.auto import tqdm

        shown = list(tqdm(frames, desc="render gif", unit="frame", total=total, leave=False, disable=not progress))
        # The palette also sees each step's last frame: where held parts turn green and holders appear.
        ref = np.concatenate([*shown[int(frames_per_part) - 1::int(frames_per_part)], finished()], axis=0)
        images = gif_images(shown[0], ref, shown[1:], total, False)
    finally:
        r.close()
    return write_gif(out, images, fps)
