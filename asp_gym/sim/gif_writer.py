"""The GIF files of the animations (:mod:`asp_gym.sim.animation`, :mod:`asp_gym.sim.animation3d`): the output path
and argument checks done before any work, one palette for every frame, and the atomic write."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from asp_gym.files import atomic_path, check_output_file
from asp_gym.sim.render import MAX_FRAME_PX

__all__ = ["RETRACT_FRAMES", "LAST_FRAME_HOLD_MS", "check_gif_path", "parse_sequence", "check_frames", "gif_images",
           "write_gif"]

RETRACT_FRAMES = 2
"""Frames per part after the release: the open gripper rises back along the descent (half-way, top)."""

LAST_FRAME_HOLD_MS = 1500
"""Display time of the final frame (the finished state) [ms]."""


def check_gif_path(path: str | os.PathLike) -> Path:
    """The output path of a GIF, checked before any work: it must end in ``.gif``, must not be a
    directory, and its parent directory must exist or be creatable and be writable (nothing is created
    here).

    :raises OutputPathError: (a ValueError) with a one-line message saying what to fix.
    """
    return check_output_file(path, "animation", suffixes=(".gif",))


def parse_sequence(sequence: Iterable[int]) -> tuple[int, ...]:
    """The part indices of a sequence (ValueError for anything else or an empty one)."""
    try:
        seq = tuple(int(a) for a in sequence)
    except (TypeError, ValueError):
        raise ValueError(f"sequence must be part indices, got {sequence!r}") from None
    if not seq:
        raise ValueError("sequence is empty: give at least one part index")
    return seq


def check_frames(width: int, height: int, frames_per_part: int) -> None:
    """Refuse a frame size outside the offscreen buffer or too few frames per part (one line each)."""
    if not (16 <= int(height) <= MAX_FRAME_PX[0] and 16 <= int(width) <= MAX_FRAME_PX[1]):
        raise ValueError(f"frame size {width}x{height} px must be within 16x16 .. "
                         f"{MAX_FRAME_PX[1]}x{MAX_FRAME_PX[0]}")
    if int(frames_per_part) < RETRACT_FRAMES + 2:
        raise ValueError(f"frames_per_part must be >= {RETRACT_FRAMES + 2}, got {frames_per_part}")


def gif_images(first: np.ndarray, ref: np.ndarray, rest: Iterable[np.ndarray], total: int, progress: bool) -> list:
    """Palette images of the frames ``first, *rest`` (``total`` in all): one palette for every frame (no colour
    flicker, small delta frames), from the first frame and ``ref`` (the finished state), which between them
    show every colour of the animation. ``progress``: a tqdm bar of the frames (on stderr)."""
    from PIL import Image
    from tqdm.auto import tqdm

    palette = Image.fromarray(np.concatenate([first, ref], axis=0)).quantize(
        colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    rest = tqdm(rest, desc="render gif", unit="frame", total=total - 1, leave=False, disable=not progress)
    return [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in (first, *rest)]


def write_gif(out: Path, images: list, fps: float) -> Path:
    """Write palette ``images`` to the GIF ``out`` atomically, ``fps`` frames per second, the last frame held
    :data:`LAST_FRAME_HOLD_MS`; returns ``out``."""
    step_ms = max(20, round(1000.0 / float(fps)))
    durations = [step_ms] * len(images)
    durations[-1] = max(step_ms, LAST_FRAME_HOLD_MS)
    with atomic_path(out) as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0)
    return out
