"""Plan strips: one panel per step, titles naming the held parts, the steps checked first; flat and 3D."""

from __future__ import annotations

import numpy as np
import pytest
from frames_pictures import bridge
from frames_tables import free_table
from PIL import Image

from asp_gym.parts import PartType
from asp_gym.sim.plan_strip import render_plan_strip, save_plan_strip_png, step_titles


def test_plan_strip_panels_and_titles(tmp_path):
    a = bridge()
    table = free_table(a)
    assert step_titles(a, [1, 0, 2], table) == ["1. part 1", "2. part 0, held [0]", "3. part 2"]
    out = save_plan_strip_png(tmp_path / "strip.png", a, [1, 0, 2], table=table, height=120, width=160, columns=2)
    with Image.open(out) as im:
        assert im.size == (2 * 160, 2 * (120 + 20))
    with pytest.raises(ValueError, match="columns must be a positive integer"):
        save_plan_strip_png(tmp_path / "s.png", a, [1], columns=0)


def test_steps_are_checked_before_rendering(tmp_path):
    a = bridge()
    with pytest.raises(ValueError, match=r"step 0 of the sequence \(part 0\) is not valid as the first placement"):
        save_plan_strip_png(tmp_path / "s.png", a, [0, 1], table=free_table(a))
    with pytest.raises(ValueError, match="step 1 .* not an unplaced part"):
        render_plan_strip(a, [1, 1])
    assert not list(tmp_path.iterdir())


def test_a_flat_plan_strip_has_a_panel_per_step_and_no_held_parts(tmp_path):
    from asp_gym import Assembly, Part
    from asp_gym.sim.checker import PlacementChecker

    a = Assembly((Part(PartType.LONG_PROFILE, 500, 0, 0), Part(PartType.SHORT_PROFILE, 500, 40, 90),
                  Part(PartType.ANGLE_BRACKET, 600, 0, 0)))
    table = PlacementChecker().table(a)
    order = table.first_valid_order()
    frames = render_plan_strip(a, order, table=table, height=60, width=80)
    assert len(frames) == 3 and all(f.shape == (60, 80, 3) for f in frames)
    assert not np.array_equal(frames[0], frames[2])  # more parts placed
    assert step_titles(a, order, table) == [f"{t + 1}. part {p}" for t, p in enumerate(order)]
    out = save_plan_strip_png(tmp_path / "flat.png", a, order, table=table, height=60, width=80)
    with Image.open(out) as im:
        assert im.size == (3 * 80, 60 + 20)
