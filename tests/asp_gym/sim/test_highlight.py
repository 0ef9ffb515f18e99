"""Highlight pictures: recoloured parts land where project_points says, and the PNG is written safely."""

from __future__ import annotations

import numpy as np
import pytest

from asp_gym import Assembly, Part, PartType
from asp_gym.parts import PART_DIMS
from asp_gym.sim.highlight import (
    check_frame_size,
    check_png_path,
    highlight_camera,
    project_points,
    render_highlight,
    save_highlight_png,
)

L = PartType.LONG_PROFILE
H, W = 240, 320


def centres(a: Assembly) -> np.ndarray:
    return np.array([(p.x_mm / 1000, p.y_mm / 1000, PART_DIMS[p.type].height_mm / 1000) for p in a.parts])


def test_recoloured_parts_appear_at_their_projected_centres():
    a = Assembly((Part(L, 500, 0, 0), Part(L, 500, 20, 0), Part(L, 500, -20, 0), Part(L, 680, 0, 0)))
    colors = {1: (1.0, 0.0, 0.0, 1.0), 3: (0.0, 1.0, 0.0, 0.9)}
    state = 0b0111  # part 3 unplaced: a green ghost
    cam = highlight_camera(a, aspect=W / H)
    frame = render_highlight(a, state, colors, height=H, width=W, camera=cam)
    assert frame.shape == (H, W, 3) and frame.dtype == np.uint8
    px = project_points(cam, centres(a), H, W)
    assert np.isfinite(px).all() and (px[:, 0] >= 0).all() and (px[:, 0] < W).all()

    def rgb(i):
        c, r = np.round(px[i]).astype(int)
        return frame[r - 1:r + 2, c - 1:c + 2].reshape(-1, 3).mean(axis=0)

    r1, r0, r3 = rgb(1), rgb(0), rgb(3)
    assert r1[0] > 2 * r1[1] and r1[0] > 2 * r1[2]  # red
    assert r3[1] > 1.3 * r3[0] and r3[1] > 1.3 * r3[2]  # a green ghost
    assert abs(r0[0] - r0[2]) < 40  # an uncoloured placed profile stays grey-blue, not red
    # the camera looks at the middle of the frame
    assert np.allclose(project_points(cam, np.array([cam.lookat]), H, W)[0], (W / 2, H / 2))


def test_save_png_and_argument_checks(tmp_path):
    a = Assembly((Part(L, 500, 0, 0), Part(L, 500, 20, 0)))
    out = save_highlight_png(tmp_path / "h.png", a, 0b01, {1: (1.0, 0.0, 0.0, 0.8)}, title="part 1: blocked",
                             legend={"placed": None, "blocked": (1.0, 0.0, 0.0, 0.8), "not placed": "ghost"},
                             height=H, width=W)
    from PIL import Image

    with Image.open(out) as im:
        assert im.width == W and im.height > H
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.png"]  # no temporary file left
    with pytest.raises(ValueError, match="must end in .png"):
        check_png_path(tmp_path / "h.jpg")
    assert check_png_path(tmp_path / "d.png") == str(tmp_path / "d.png")
    (tmp_path / "d.png").mkdir()
    with pytest.raises(ValueError, match="is a directory"):
        check_png_path(tmp_path / "d.png")
    assert check_png_path(tmp_path / "new" / "h.png") and not (tmp_path / "new").exists()  # created on writing
    with pytest.raises(ValueError, match="frame size"):
        check_frame_size(2000, 100)
    with pytest.raises(ValueError, match="part 5 is not a part"):
        render_highlight(a, 0, {5: (1.0, 0.0, 0.0, 1.0)}, height=H, width=W)
