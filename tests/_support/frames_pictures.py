"""A tiny 3D frame with known held states, and pixel tests for pictures of it (tests/asp_gym/sim/test_render3d.py,
test_animation3d.py, test_plan_strip.py)."""

from __future__ import annotations

import numpy as np

from asp_gym.assembly3d import Assembly3D, Part3D
from asp_gym.parts import PartType

H, W = 240, 320
POST, BEAM, BRACKET = PartType.POST, PartType.LONG_PROFILE, PartType.ANGLE_BRACKET


def bridge() -> Assembly3D:
    """Part 0: a 180 mm beam along y on top of posts 1 (y = -60) and 2 (y = +60), each 100 mm tall. The beam on
    one post is held (its centre of mass is 60 mm beyond the post); on both it stands."""
    a = Assembly3D([Part3D(POST, 500, -60, 50, (0, 1, 0)), Part3D(POST, 500, 60, 50, (0, 1, 0)),
                    Part3D(BEAM, 500, 0, 110, (0, 0, 1))])
    assert a.parts[0].type == BEAM and a.parts[1].y_mm == -60 and a.parts[2].y_mm == 60
    return a


def held_pixels(frame: np.ndarray) -> int:
    """Pixels in the held parts' green (the table, the profiles, the ghosts and the robot are not green)."""
    f = frame.astype(float)
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    return int(((g > 1.6 * r) & (g > 1.4 * b) & (g > 60)).sum())


def rgb_at(frame: np.ndarray, px) -> np.ndarray:
    c, r = np.round(px).astype(int)
    return frame[r - 1:r + 2, c - 1:c + 2].reshape(-1, 3).mean(axis=0)
