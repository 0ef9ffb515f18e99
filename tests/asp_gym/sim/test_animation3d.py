"""3D GIFs: frames along the checker's motions (the part lands where the gripper lets go), the parked-arm drop,
the frame count, and steps checked before anything is written."""

from __future__ import annotations

import numpy as np
import pytest
from frames_pictures import H, W, bridge, held_pixels
from frames_tables import free_table
from PIL import Image

from asp_gym.sim.checker3d import FramesChecker
from asp_gym.sim.render import SceneRenderer


def test_gif_of_a_three_part_plan_along_the_checkers_motions(tmp_path):
    from asp_gym.sim.animation import render_sequence_gif

    a = bridge()
    checker = FramesChecker()
    table = checker.table(a)
    assert table.is_valid_sequence((1, 2, 0)) and not table.is_valid(0, 0)
    out = render_sequence_gif(a, [1, 2, 0], tmp_path / "plan.gif", width=160, height=120, frames_per_part=4,
                              table=table)
    with Image.open(out) as im:
        assert im.n_frames == 12 and im.size == (160, 120)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.gif"]
    with pytest.raises(ValueError, match=r"step 0 of the sequence \(part 0\) is not valid as the first placement: "
                                         "unsupported"):
        render_sequence_gif(a, [0, 1, 2], tmp_path / "bad.gif", table=table)
    with pytest.raises(ValueError, match="step 1 .* not an unplaced part"):
        render_sequence_gif(a, [1, 1], tmp_path / "bad.gif", table=table)
    assert not (tmp_path / "bad.gif").exists()


def test_frames_follow_the_motion_and_the_part_lands_where_the_gripper_releases_it():
    from asp_gym.sim.animation3d import _camera, _motion_shots, _Tcp, render_frames_sequence

    a = bridge()
    checker = FramesChecker()
    table = checker.table(a)
    frames = render_frames_sequence(a, [1, 2, 0], width=W, height=H, frames_per_part=6, table=table,
                                    checker=checker)
    assert len(frames) == 18
    k = table.free_variants(0, 1)[0]
    motion = checker.motion(a, 1, k)
    last = int(np.flatnonzero(motion.held)[-1])
    q = np.r_[motion.q[last], motion.fingers[last], motion.fingers[last]]
    assert np.allclose(q, checker.final_configuration(a, 1, k))
    cam = _camera(a, checker.robot, _motion_shots(a, (1, 2, 0), table, checker, _Tcp(checker.robot), 6), W / H)
    r = SceneRenderer(checker.robot, height=H, width=W, antialias=False, sites=False)
    try:
        carried_at_target = r.render(a, 0, q, held=(1, np.eye(4)), camera=cam)
        lifted = np.eye(4)
        lifted[2, 3] = 0.05
        carried_above = r.render(a, 0, q, held=(1, lifted), camera=cam)
    finally:
        r.close()
    assert np.array_equal(frames[3], carried_at_target)  # the 4th frame: the last carried pose, at the target
    assert not np.array_equal(frames[3], carried_above)
    assert not np.array_equal(frames[0], frames[3])  # the arm moves


def test_parked_gif_shows_the_held_beam_green(tmp_path):
    from asp_gym.sim.animation3d import render_frames_gif

    a = bridge()
    table = free_table(a)  # support and stability only: the beam may go onto one post, held
    out = render_frames_gif(a, [1, 0, 2], tmp_path / "plan.gif", width=160, height=120, frames_per_part=4,
                            table=table, parked=True)
    with Image.open(out) as im:
        assert im.n_frames == 12
        im.seek(7)  # the beam just placed on one post: held, drawn green
        assert held_pixels(np.asarray(im.convert("RGB"))) > 20
        im.seek(11)  # the finished frame: nothing held
        assert held_pixels(np.asarray(im.convert("RGB"))) == 0
