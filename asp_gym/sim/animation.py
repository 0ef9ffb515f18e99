"""Animated GIFs of assembly sequences: the arm carries each part down the descent the checker validated.

For every step of a sequence the placed parts lie on the table, the gripper holds the next part (closed
on it at the grasp width) and descends along the top-down trajectory of a grasp variant that is valid
in that state -- the same IK solutions :class:`~asp_gym.sim.checker.PlacementChecker` checks for reach
and collisions -- then lets go and rises back to the pre-place pose, leaving the part placed. Frames
interpolate the arm joints between the IK solutions of the descent poses (linearly in the tcp height),
so the animation shows exactly the motion whose validity the table records; nothing is re-planned.

::

    from asp_gym.sim.animation import render_sequence_gif
    render_sequence_gif(assembly, [1, 0, 2], "plan.gif")          # asp-gym render a.json --out plan.gif

Needs an offscreen GL backend (``MUJOCO_GL=egl``) and Pillow (a dependency of matplotlib).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from asp_gym.assembly import Assembly
from asp_gym.core import FailureReason, ValidityTable, parts_from_state
from asp_gym.parts import PART_DIMS
from asp_gym.sim.checker import PlacementChecker
from asp_gym.sim.gif_writer import (
    RETRACT_FRAMES,
    check_frames,
    check_gif_path,
    gif_images,
    parse_sequence,
    write_gif,
)
from asp_gym.sim.grasps import descent_targets, finger_opening_m
from asp_gym.sim.render import SceneRenderer
from asp_gym.sim.robot import RobotSpec
from asp_gym.sim.view import framing_camera

__all__ = ["render_sequence_frames", "render_sequence_gif"]

CAMERA_AZIMUTH_OFFSET_DEG = 250.0
"""Camera view direction relative to the robot-base -> assembly direction [deg]: 180 would look straight
back at the robot from beyond the assembly, where the arm hides the parts; 250 looks from the side and a
little from the front."""

CAMERA_ELEVATION_DEG = -40.0

MIN_VIEW_M = 0.3
"""The view covers at least a square of this side around the assembly's centre on the table [m], so
that a small assembly is not shown as a close-up of the gripper."""

@dataclass(frozen=True)
class _Step:
    """One placement of the sequence, with the descent it is animated along."""

    part: int
    variant: int
    state: int  # parts placed before this step
    q: np.ndarray  # (P, 7) IK solutions of the descent poses, top first
    heights_mm: tuple[float, ...]  # tcp height above the target at each pose (decreasing)
    finger_m: float  # finger travel when gripping the part


def _why(table: ValidityTable, state: int, part: int) -> str:
    reason, blockers = table.reason(state, part)
    n = table.num_parts
    if reason == FailureReason.NOT_A_PART:
        return f"not a part (the assembly has parts 0..{n - 1})"
    if reason == FailureReason.ALREADY_PLACED:
        return "already placed earlier in the sequence"
    if reason == FailureReason.UNREACHABLE:
        return "unreachable (no grasp variant's descent is solved by IK without touching the table)"
    if reason == FailureReason.UNSUPPORTED:
        if state == 0:
            return "unsupported (an angle bracket cannot be placed first)"
        return "unsupported (it touches no placed part)"
    if reason == FailureReason.BLOCKED:
        return f"blocked by parts {list(blockers)} (every reachable grasp variant touches one of them)"
    return str(reason)


def _plan_steps(assembly: Assembly, seq: tuple[int, ...], checker: PlacementChecker,
                table: ValidityTable) -> list[_Step]:
    """The animated descent of every step; raises ValueError naming the first invalid step."""
    if table.num_parts != assembly.num_parts:
        raise ValueError(f"validity table has {table.num_parts} parts, the assembly {assembly.num_parts}")
    steps, state = [], 0
    for t, a in enumerate(seq):
        if not table.is_valid(state, a):
            after = f"after parts {list(parts_from_state(state))}" if state else "as the first placement"
            raise ValueError(f"step {t} of the sequence (part {a}) is not valid {after}: {_why(table, state, a)}")
        part = assembly.parts[a]
        k = table.free_variants(state, a)[0]
        q, ok = checker.trajectory(part, k)
        if not ok:
            raise ValueError(f"step {t} (part {a}): the validity table says grasp variant {k} is reachable but "
                             f"the IK of robot {checker.robot.name!r} fails on it; was the table computed for "
                             "another robot?")
        v = checker.variants(part.type)[k]
        steps.append(_Step(a, k, state, np.asarray(q, dtype=float), checker.descent_mm,
                           finger_opening_m(part.type, v)))
        state |= 1 << a
    return steps


def _descent_heights(frames: int, top_mm: float) -> np.ndarray:
    """Tcp heights [mm] of ``frames`` descent frames from ``top_mm`` to 0, slowing towards contact."""
    s = np.linspace(0.0, 1.0, frames)
    return top_mm * (1.0 - s) ** 1.5


def _joints_at(step: _Step, heights_mm: np.ndarray) -> np.ndarray:
    """Arm joints (F, 7) at tcp heights along the descent: piecewise-linear between the IK poses."""
    h = np.asarray(step.heights_mm)[::-1]  # increasing, for np.interp
    q = step.q[::-1]
    return np.stack([np.interp(heights_mm, h, q[:, j]) for j in range(7)], axis=1)


def _camera(assembly: Assembly, checker: PlacementChecker, steps: list[_Step], aspect: float):
    """A camera on the assembly's centre that keeps every part and the gripper at each descent start
    in view."""
    pts = []
    for p in assembly.parts:
        x0, x1, y0, y1 = (v / 1000.0 for v in p.footprint_mm)
        top = PART_DIMS[p.type].height_mm / 1000.0
        pts += [(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (0.0, top)]
    reach_up = checker.robot.tool_length_m + 0.03  # flange and the coupling above it
    for st in steps:
        part = assembly.parts[st.part]
        targets, _ = descent_targets(part, checker.variants(part.type)[st.variant], st.heights_mm)
        start = targets[0]
        pts += [tuple(start), (start[0], start[1], start[2] + reach_up)]
    pts = np.asarray(pts)
    cx, cy = 0.5 * (pts[:, :2].min(axis=0) + pts[:, :2].max(axis=0))
    h = MIN_VIEW_M / 2
    pts = np.vstack([pts, [(cx + dx, cy + dy, 0.0) for dx in (-h, h) for dy in (-h, h)]])
    bx, by = checker.robot.base_pos_m[:2]
    towards = math.degrees(math.atan2(cy - by, cx - bx))
    return framing_camera(pts, azimuth_deg=towards + CAMERA_AZIMUTH_OFFSET_DEG,
                          elevation_deg=CAMERA_ELEVATION_DEG, aspect=aspect, margin=1.08)


def _frames(r: SceneRenderer, assembly: Assembly, steps: list[_Step], checker: PlacementChecker, cam,
            frames_per_part: int):
    """Yield the RGB frames (H, W, 3) uint8 of the animation, ``frames_per_part`` per step."""
    open_m = checker.robot.gripper_max_opening_mm / 2000.0
    for st in steps:
        top = st.heights_mm[0]
        down = _joints_at(st, _descent_heights(frames_per_part - RETRACT_FRAMES, top))
        up = _joints_at(st, np.linspace(0.0, top, RETRACT_FRAMES + 1)[1:])
        pos, mat = checker.ik.fk(np.vstack([down, st.q[-1:]]))
        # The held part moves rigidly with the tcp, from where it is at the grasp (target) pose.
        R_goal, p_goal = mat[-1], pos[-1]
        for qj, pj, Rj in zip(down, pos[:-1], mat[:-1], strict=True):
            T = np.eye(4)
            T[:3, :3] = Rj @ R_goal.T
            T[:3, 3] = pj - T[:3, :3] @ p_goal
            arm = np.concatenate([qj, [st.finger_m, st.finger_m]])
            yield r.render(assembly, st.state, arm, held=(st.part, T), camera=cam)
        released = min(st.finger_m + 0.01, open_m)
        for qj in up:
            arm = np.concatenate([qj, [released, released]])
            yield r.render(assembly, st.state | (1 << st.part), arm, camera=cam)


def _renderer(checker: PlacementChecker, width: int, height: int) -> SceneRenderer:
    return SceneRenderer(checker.robot, height=int(height), width=int(width), antialias=False, sites=False)


def render_sequence_frames(
    assembly: Assembly,
    sequence: Iterable[int],
    *,
    robot: RobotSpec | str | None = None,
    width: int = 480,
    height: int = 360,
    frames_per_part: int = 12,
    table: ValidityTable | None = None,
) -> list[np.ndarray]:
    """The frames of :func:`render_sequence_gif` as RGB arrays (H, W, 3) uint8, ``frames_per_part`` per
    part of ``sequence`` (same arguments and errors; nothing is written)."""
    if getattr(assembly, "level", "flat") == "frames3d":
        from asp_gym.sim.animation3d import render_frames_sequence

        return render_frames_sequence(assembly, sequence, robot=robot, width=width, height=height,
                                      frames_per_part=frames_per_part, table=table)
    seq = parse_sequence(sequence)
    check_frames(width, height, frames_per_part)
    checker = PlacementChecker(robot)
    steps = _plan_steps(assembly, seq, checker, table if table is not None else checker.table(assembly))
    r = _renderer(checker, width, height)
    try:
        cam = _camera(assembly, checker, steps, width / height)
        return list(_frames(r, assembly, steps, checker, cam, int(frames_per_part)))
    finally:
        r.close()


def render_sequence_gif(
    assembly: Assembly,
    sequence: Iterable[int],
    path: str | os.PathLike,
    *,
    robot: RobotSpec | str | None = None,
    width: int = 480,
    height: int = 360,
    frames_per_part: int = 12,
    fps: float = 8.0,
    table: ValidityTable | None = None,
    progress: bool = False,
) -> Path:
    """Write an animated GIF of the arm placing the parts of ``assembly`` in the order ``sequence``.

    Per step: ``frames_per_part - 2`` frames of the held part descending from the pre-place pose
    (150 mm up) to its target along the checker's IK trajectory of the first grasp variant that is free
    in that state, then 2 frames of the opened gripper rising back, the part left placed. Parts not yet
    placed are drawn as translucent ghosts at their targets. The camera looks at the assembly's centre
    from a distance that keeps every part and the gripper at each descent start in view; the last frame
    (every part of ``sequence`` placed) is held for 1.5 s. Consecutive identical frames, if any, are
    merged by the GIF encoder (their display times add up).

    :param assembly: the assembly.
    :param sequence: part indices in placement order (a complete order or a valid prefix of one).
    :param path: output file, ending in ``.gif``; its parent directory is created if missing. Written
        atomically (a temporary file in the same directory, then ``os.replace``).
    :param robot: robot spec or name (default ``"iiwa7"``).
    :param width, height: frame size [px].
    :param frames_per_part: frames per placed part (>= 4).
    :param fps: frames per second (at most 50).
    :param table: the assembly's validity table for ``robot`` (default: computed with
        :class:`~asp_gym.sim.checker.PlacementChecker`); it must come from a checker with default
        settings, whose trajectories are the ones animated.
    :param progress: show a tqdm progress bar of the rendered frames (on stderr).
    :returns: the path written.
    :raises ValueError: for a bad output path, size or frame count (before any work), or a step of
        ``sequence`` that is not valid in its state (naming the step, the part and why: unreachable,
        blocked by which placed parts, unsupported), before anything is rendered or written.

    A 3D assembly (``assembly.level == "frames3d"``) is animated by
    :func:`asp_gym.sim.animation3d.render_frames_gif` with the same arguments: the arm follows the
    :class:`~asp_gym.sim.checker3d.FramesChecker` motion of each placement (transit, approach, release,
    retreat), ``table`` a :class:`~asp_gym.core3d.FramesValidityTable` of that checker (default: computed);
    its held parts are drawn green and their holders translucent.
    """
    if getattr(assembly, "level", "flat") == "frames3d":
        from asp_gym.sim.animation3d import render_frames_gif

        return render_frames_gif(assembly, sequence, path, robot=robot, width=width, height=height,
                                 frames_per_part=frames_per_part, fps=fps, table=table, progress=progress)
    out = check_gif_path(path)
    seq = parse_sequence(sequence)
    check_frames(width, height, frames_per_part)
    if not (0.0 < float(fps) <= 50.0):  # GIF delays are in 10 ms steps; players slow delays < 20 ms
        raise ValueError(f"fps must be in (0, 50], got {fps}")
    checker = PlacementChecker(robot)
    steps = _plan_steps(assembly, seq, checker, table if table is not None else checker.table(assembly))
    r = _renderer(checker, width, height)
    try:
        cam = _camera(assembly, checker, steps, width / height)
        frames = _frames(r, assembly, steps, checker, cam, int(frames_per_part))
        first = next(frames)
        ref = r.render(assembly, sum(1 << st.part for st in steps), None, camera=cam)
        images = gif_images(first, ref, frames, len(steps) * int(frames_per_part), progress)
    finally:
        r.close()
    return write_gif(out, images, fps)
