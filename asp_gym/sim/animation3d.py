"""Animated GIFs of the 3D level (``frames3d``): each part of a sequence moves into its place, the placed parts
of held clusters drawn green with their holders (:mod:`asp_gym.sim.render3d`).

Two ways to move the arm:

* the checker's motions (default): per step, the :meth:`asp_gym.sim.checker3d.FramesChecker.motion` of the
  first grasp variant that is free in that state (transit from home, approach, release, retreat), the part
  moving rigidly with the tool-centre point while ``motion.held`` says it is in the gripper and placed after;
  ``frames_per_part - 2`` frames while it is carried (half along the transit, half along the approach), 2 along
  the release and retreat. The validity table (default ``checker.table(assembly)``) is checked step by step
  first; it must be the checker's, whose variants are animated;
* ``parked=True``: the arm stays at ``arm_q`` (default :func:`asp_gym.sim.view.parked_arm`) and each part
  comes down from :data:`DROP_MM` above its target, ``frames_per_part`` frames, the last one with it placed;
  no checker is needed, and a ``table`` (any validity table of the assembly), if given, is checked.

Either way the parts of held clusters are drawn green and their holders translucent (the table's
``stability`` facts, or :func:`asp_gym.stability.stability_facts`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from asp_gym.assembly3d import Assembly3D
from asp_gym.core import parts_from_state
from asp_gym.sim.gif_writer import (
    RETRACT_FRAMES,
    check_frames,
    check_gif_path,
    gif_images,
    parse_sequence,
    write_gif,
)
from asp_gym.sim.render import SceneRenderer
from asp_gym.sim.render3d import frames_camera
from asp_gym.sim.robot import RobotSpec, get_robot

__all__ = ["DROP_MM", "check_sequence", "render_frames_sequence", "render_frames_gif"]

DROP_MM = 150.0
"""With ``parked=True`` a part comes down from this far above its target [mm] (the flat level's pre-place height)."""


def check_sequence(assembly: Any, seq: tuple[int, ...], table: Any) -> None:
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
    """Forward kinematics of the robot's tool-centre point (in the scene's world frame, base placed as drawn)."""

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


def _carried_samples(motion: Any, n_carried: int) -> np.ndarray:
    """Path indices of the frames while the part is carried: half along the second half of the transit (the
    arm coming into view), half along the approach (ending at the last carried pose, the placement)."""
    carried = np.flatnonzero(np.asarray(motion.held, dtype=bool))
    phases = np.asarray(motion.phase)[carried]
    transit, approach = carried[phases == "transit"], carried[phases != "transit"]
    transit = transit[len(transit) // 2:]
    n_transit = n_carried // 2 if len(transit) and len(approach) else (n_carried if len(transit) else 0)
    pick = [transit[np.linspace(0, len(transit) - 1, n_transit).round().astype(int)]] if n_transit else []
    if n_carried - n_transit:
        pick.append(approach[np.linspace(0, len(approach) - 1, n_carried - n_transit).round().astype(int)])
    return np.concatenate(pick)


@dataclass(frozen=True)
class _Shot:
    """One frame: the placed parts, the arm joints (None: parked) and the carried part with its transform."""

    state: int
    arm: np.ndarray | None
    carried: tuple[int, np.ndarray] | None = None
    tcp_m: np.ndarray | None = None  # (3,) where the tool-centre point is (None: the arm is parked)
    framed: bool = True  # the camera keeps the tcp and the carried part of this frame in view


def _motion_shots(assembly: Assembly3D, seq, table, checker, tcp: _Tcp, frames_per_part: int) -> list[_Shot]:
    """Frames along the checker's motions: the part carried while ``motion.held``, placed after it."""
    shots, state = [], 0
    for a in seq:
        k = table.free_variants(state, a)[0]
        motion = checker.motion(assembly, a, k)
        path = np.column_stack([motion.q, motion.fingers, motion.fingers])
        inv_place = np.linalg.inv(tcp.pose(checker.final_configuration(assembly, a, k)))
        for j in _carried_samples(motion, frames_per_part - RETRACT_FRAMES):
            T = tcp.pose(path[j])
            framed = motion.phase[j] != "transit"  # the arm swings in from the home pose, outside the view
            shots.append(_Shot(state, path[j], (a, T @ inv_place), T[:3, 3], framed))
        state |= 1 << a
        last_carried = int(np.flatnonzero(np.asarray(motion.held, dtype=bool))[-1])
        for j in np.linspace(last_carried, len(path) - 1, RETRACT_FRAMES + 1)[1:].round().astype(int):
            shots.append(_Shot(state, path[j], None, tcp.pose(path[j])[:3, 3]))
    return shots


def _drop_shots(seq, arm_q: np.ndarray | None, frames_per_part: int) -> list[_Shot]:
    """Frames of each part coming down from DROP_MM above its target, the arm fixed; the last one placed."""
    shots, state = [], 0
    heights = DROP_MM * (1.0 - np.linspace(0.0, 1.0, frames_per_part)) ** 1.5
    for a in seq:
        for h in heights[:-1]:
            T = np.eye(4)
            T[2, 3] = h / 1000.0
            shots.append(_Shot(state, arm_q, (a, T)))
        state |= 1 << a
        shots.append(_Shot(state, arm_q))
    return shots


def _camera(assembly: Assembly3D, robot: RobotSpec, shots: list[_Shot], aspect: float) -> mujoco.MjvCamera:
    """:func:`frames_camera` that also keeps the tool-centre point and the carried part's box in view in every
    framed frame (a parked arm's drops and a motion's approach, release and retreat; the transit from the home
    pose enters the view from outside)."""
    extra = [s.tcp_m for s in shots if s.framed and s.tcp_m is not None]
    for s in shots:
        if s.framed and s.carried is not None:
            a, T = s.carried
            x0, x1, y0, y1, z0, z1 = (v / 1000.0 for v in assembly.parts[a].box_mm)
            corners = np.array([(x, y, z, 1.0) for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
            extra += list((corners @ T.T)[:, :3])
    return frames_camera(assembly, robot, aspect=aspect, extra_points_m=np.array(extra).reshape(-1, 3), margin=1.08)


def _prepare(assembly: Assembly3D, sequence: Iterable[int], robot, width: int, height: int, frames_per_part: int,
             table: Any, checker: Any, parked: bool, arm_q: np.ndarray | None
             ) -> tuple[SceneRenderer, Iterator[np.ndarray], Callable[[], np.ndarray], int]:
    """Check the arguments and the steps, then: the renderer (the caller closes it), the frames (lazy), a
    function rendering the finished state, and the number of frames."""
    seq = parse_sequence(sequence)
    check_frames(width, height, frames_per_part)
    if not parked and checker is None:
        from asp_gym.sim.checker3d import FramesChecker

        checker = FramesChecker(robot)
    spec = get_robot(robot) if parked else checker.robot
    if table is None and not parked:
        table = checker.table(assembly)
    check_sequence(assembly, seq, table)
    stability = getattr(table, "stability", None)
    fpp = int(frames_per_part)
    shots = _drop_shots(seq, arm_q, fpp) if parked else _motion_shots(assembly, seq, table, checker, _Tcp(spec), fpp)
    cam = _camera(assembly, spec, shots, width / height)
    r = SceneRenderer(spec, height=int(height), width=int(width), antialias=False, sites=False)
    frames = (r.render(assembly, s.state, s.arm, held=s.carried, camera=cam, stability=stability) for s in shots)
    full = sum(1 << a for a in seq)
    return r, frames, lambda: r.render(assembly, full, arm_q, camera=cam, stability=stability), len(shots)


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
    parked: bool = False,
    arm_q: np.ndarray | None = None,
) -> list[np.ndarray]:
    """The frames (H, W, 3) uint8 of :func:`render_frames_gif`, ``frames_per_part`` per part of ``sequence``
    (same arguments and errors; nothing is written)."""
    r, frames, _, _ = _prepare(assembly, sequence, robot, width, height, frames_per_part, table, checker, parked,
                               arm_q)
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
    parked: bool = False,
    arm_q: np.ndarray | None = None,
    progress: bool = False,
) -> Path:
    """Write an animated GIF of the parts of the 3D ``assembly`` placed in the order ``sequence``: per part
    ``frames_per_part`` frames (see the module docstring for the two kinds of motion), the last frame (every
    part of ``sequence`` placed) held 1.5 s; consecutive identical frames, if any, are merged by the encoder.

    :param assembly: the 3D assembly.
    :param sequence: part indices in placement order (a complete order or a prefix of one).
    :param path: output file, ending in ``.gif``, written atomically (its directory created if missing).
    :param robot: robot spec or name (default ``"iiwa7"``; a given checker's own robot wins).
    :param width, height: frame size [px].
    :param frames_per_part: frames per placed part (>= 4).
    :param fps: frames per second (at most 50).
    :param table: the assembly's :class:`~asp_gym.core3d.FramesValidityTable` (its ``stability`` facts colour
        the held parts); default ``checker.table(assembly)``, or none with ``parked=True`` (nothing checked).
    :param checker: the :class:`~asp_gym.sim.checker3d.FramesChecker` whose motions are animated (default one
        for ``robot``); unused with ``parked=True``.
    :param parked: keep the arm fixed and let the parts come down into place (see the module docstring).
    :param arm_q: the fixed arm pose with ``parked=True`` (7 or 9 joints); default the parked arm.
    :param progress: a tqdm progress bar of the rendered frames (on stderr).
    :raises ValueError: for a bad path, size, frame count or fps, or a step that is not an unplaced part or
        (with a table) not valid in its state, before anything is rendered or written.
    """
    out = check_gif_path(path)
    if not (0.0 < float(fps) <= 50.0):
        raise ValueError(f"fps must be in (0, 50], got {fps}")
    r, frames, finished, total = _prepare(assembly, sequence, robot, width, height, frames_per_part, table, checker,
                                          parked, arm_q)
    try:
        from tqdm.auto import tqdm

        shown = list(tqdm(frames, desc="render gif", unit="frame", total=total, leave=False, disable=not progress))
        # The palette also sees each step's last frame: where held parts turn green and holders appear.
        ref = np.concatenate([*shown[int(frames_per_part) - 1::int(frames_per_part)], finished()], axis=0)
        images = gif_images(shown[0], ref, shown[1:], total, False)
    finally:
        r.close()
    return write_gif(out, images, fps)
