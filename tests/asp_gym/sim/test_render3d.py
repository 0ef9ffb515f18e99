"""Pictures of the 3D level: parts where their boxes are in every orientation, the held colour and the holder
only when something is held, the arm pose an argument, 3D highlights, the rendering helper process, the env's path."""

from __future__ import annotations

import numpy as np
import pytest
from frames_pictures import BEAM, BRACKET, POST, H, W, bridge, held_pixels, rgb_at
from PIL import Image

from asp_gym.assembly3d import Assembly3D, Part3D
from asp_gym.orientation import ORIENTATIONS
from asp_gym.parts import PartType
from asp_gym.sim.checker3d import FramesChecker
from asp_gym.sim.highlight import parked_arm, project_points, render_highlight
from asp_gym.sim.render import SceneRenderer, save_png
from asp_gym.sim.render3d import (
    HELD_RGBA,
    HOLDER_RGBA,
    build_frame_scene,
    frames_camera,
    holder_box_mm,
    paint_frame_state,
)
from asp_gym.sim.robot import get_robot
from asp_gym.sim.scene import scene_template
from asp_gym.stability import stability_facts


def test_parts_appear_at_their_projected_boxes(tmp_path):
    a = bridge()
    cam = frames_camera(a, aspect=W / H)
    r = SceneRenderer(height=H, width=W)
    try:
        full = r.render(a, 0b111, camera=cam)
        red = r.render(a, 0b111, camera=cam, colors={0: (1.0, 0.0, 0.0, 1.0)})
        posts_only = r.render(a, 0b110, camera=cam)
    finally:
        r.close()
    save_png(tmp_path / "frame.png", full)
    with Image.open(tmp_path / "frame.png") as im:
        assert im.size == (W, H) and np.array_equal(np.asarray(im), full)
    # the beam's top face, 6 mm off its slot line; a post's top end
    beam_top = np.array([(0.506, 0.03, 0.12)])
    post_top = np.array([(0.5, -0.06, 0.1)])
    pb, pp = project_points(cam, beam_top, H, W)[0], project_points(cam, post_top, H, W)[0]
    assert 0 <= pb[0] < W and 0 <= pb[1] < H and 0 <= pp[0] < W and 0 <= pp[1] < H
    beam = rgb_at(full, pb)
    assert beam[2] > beam[0] + 10  # the profile's blue-grey, not the beige table
    assert rgb_at(red, pb)[0] > 2.5 * rgb_at(red, pb)[1]  # recoloured red in place
    assert np.abs(rgb_at(posts_only, pb) - beam).sum() > 30  # unplaced: a ghost, not the solid profile
    assert rgb_at(full, pp)[2] > rgb_at(full, pp)[0]  # the post stands where its box is
    assert np.allclose(project_points(cam, np.array([cam.lookat]), H, W)[0], (W / 2, H / 2))


def test_held_colour_and_holder_appear_only_when_a_part_is_held():
    a = bridge()
    facts = stability_facts(a)
    assert facts.held_parts(0b011) == 0b001 and facts.holder_parts(0b011) == 0b001
    assert facts.held_parts(0b111) == 0 and facts.held_parts(0b010) == 0
    cam = frames_camera(a, aspect=W / H)
    r = SceneRenderer(height=H, width=W)
    try:
        frames = {s: r.render(a, s, camera=cam) for s in (0b010, 0b011, 0b111)}
    finally:
        r.close()
    assert held_pixels(frames[0b011]) > 200
    assert held_pixels(frames[0b010]) == 0 and held_pixels(frames[0b111]) == 0
    # the holder: the column above the beam is tinted green while it is held
    above = project_points(cam, np.array([(0.5, 0.0, 0.16)]), H, W)[0]  # 40 mm above the beam
    assert 0 <= above[0] < W and 0 <= above[1] < H
    tinted, clear = rgb_at(frames[0b011], above), rgb_at(frames[0b111], above)
    assert (tinted[1] - tinted[0]) > (clear[1] - clear[0]) + 10


def test_paint_frame_state_sets_held_colour_ghosts_and_holders():
    a = bridge()
    scene, geoms = build_frame_scene(scene_template(get_robot(None), held=[], visual=True), a)
    m = scene.model
    paint_frame_state(m, geoms, 0b011, stability_facts(a))
    assert np.allclose(m.geom_rgba[geoms.solid[0][0]], HELD_RGBA)
    assert m.geom_rgba[geoms.solid[1][0], 3] == 1.0 and not np.allclose(m.geom_rgba[geoms.solid[1][0]], HELD_RGBA)
    assert (m.geom_rgba[geoms.solid[2], 3] == 0).all() and (m.geom_rgba[geoms.ghost[2], 3] > 0).all()
    assert (m.geom_rgba[geoms.ghost[0], 3] == 0).all()
    assert m.geom_rgba[geoms.holder[0], 3] == pytest.approx(HOLDER_RGBA[3])
    assert m.geom_rgba[geoms.holder[1], 3] == 0 and m.geom_rgba[geoms.holder[2], 3] == 0
    # the holder box: the beam's top face + 10 mm each side, 250 mm tall
    assert holder_box_mm(a.parts[0]) == (480.0, 520.0, -100.0, 100.0, 120.0, 370.0)
    from asp_gym.sim import scene3d
    from asp_gym.sim.checker3d import poses_of

    assert all(np.allclose(holder_box_mm(p), scene3d.holder_box_mm(q))  # the volume the checker tests
               for p, q in zip(a.parts, poses_of(a), strict=True))
    g = geoms.holder[0]
    assert np.allclose(m.geom_pos[g], (0.5, 0.0, 0.245)) and np.allclose(m.geom_size[g], (0.02, 0.1, 0.125))
    paint_frame_state(m, geoms, 0b111, stability_facts(a))
    assert all(m.geom_rgba[geoms.holder[i], 3] == 0 for i in range(3))


@pytest.mark.parametrize("ptype", [BEAM, POST, BRACKET])
def test_visual_boxes_are_the_parts_world_boxes_in_every_orientation(ptype):
    parts = [Part3D(ptype, 500, 0, 60, o.quarter_turns) for o in ORIENTATIONS]
    template = scene_template(get_robot(None), held=[], visual=True)
    for p in parts:
        a = _alone(p)
        p = a.parts[0]
        scene, geoms = build_frame_scene(template, a)
        m = scene.model
        boxes = {m.geom(g).name: _box(m, g) for g in geoms.solid[0]}
        if ptype == BRACKET:
            assert np.allclose(boxes["part0_vis_foot"], p.collision_boxes_mm[0])  # the L's foot, turned
            leg = boxes["part0_vis_leg"]
            assert _inside(leg, p.box_mm) and _inside(p.collision_boxes_mm[1], leg)
        else:
            assert np.allclose(boxes["part0_vis"], p.collision_boxes_mm[0])


def _alone(p: Part3D) -> Assembly3D:
    """``p`` resting on the table (moved down so its bottom is at z = 0)."""
    return Assembly3D([Part3D(p.type, p.x_mm, p.y_mm, p.extents_mm[2] / 2, p.rot)])


def _box(m, g) -> tuple[float, ...]:
    c, h = m.geom_pos[g] * 1000, m.geom_size[g] * 1000
    return tuple(v for k in range(3) for v in (c[k] - h[k], c[k] + h[k]))


def _inside(inner, outer, tol=1e-6) -> bool:
    return all(inner[2 * k] >= outer[2 * k] - tol and inner[2 * k + 1] <= outer[2 * k + 1] + tol for k in range(3))


def test_arm_pose_is_an_argument_and_flat_assemblies_refuse_3d_options():
    from asp_gym import Assembly, Part

    a = bridge()
    r = SceneRenderer(height=H, width=W)
    try:
        parked = r.render(a, 0b111)
        assert np.array_equal(parked, r.render(a, 0b111, parked_arm(a)))  # the default: the parked arm
        home = np.array([0.0, np.radians(30.0), 0.0, np.radians(-90.0), 0.0, np.radians(60.0), 0.0])
        assert not np.array_equal(parked, r.render(a, 0b111, home))
        flat = Assembly((Part(PartType.LONG_PROFILE, 500, 0, 0),))
        with pytest.raises(ValueError, match="for 3D assemblies"):
            r.render(flat, 1, stability=stability_facts(a))
        with pytest.raises(ValueError, match="for 3D assemblies"):
            r.render(flat, 1, colors={0: (1.0, 0.0, 0.0, 1.0)})
        assert r.render(flat, 1).shape == (H, W, 3)  # the same renderer draws both levels
    finally:
        r.close()


def test_highlight_of_a_3d_assembly_recolours_parts():
    a = bridge()
    cam = frames_camera(a, aspect=W / H)
    frame = render_highlight(a, 0b111, {0: (1.0, 0.0, 0.0, 1.0)}, height=H, width=W, camera=cam)
    px = project_points(cam, np.array([(0.506, 0.03, 0.12)]), H, W)[0]
    c = rgb_at(frame, px)
    assert c[0] > 2.5 * c[1]


def test_the_rendering_helper_process_draws_3d_frames_like_the_local_renderer():
    # a renderer in a process forked after GL renders in a fresh interpreter: the 3D arguments must reach it
    from asp_gym.sim.render import _RenderProcess

    a = bridge()
    cam = frames_camera(a, aspect=W / H)
    kwargs = {"held": (2, np.eye(4)), "camera": cam, "colors": {1: (1.0, 0.0, 0.0, 1.0)}}
    r = SceneRenderer(height=H, width=W)
    try:
        local = r.render(a, 0b011, None, **kwargs)
    finally:
        r.close()
    remote = _RenderProcess(get_robot(None), H, W, True, True)
    try:
        assert np.array_equal(remote.render(a, 0b011, None, **kwargs), local)
    finally:
        remote.close()


def test_the_envs_render_path_draws_the_gripper_at_the_last_placement():
    # AssemblySeqEnv.render: SceneRenderer.render(assembly, state, arm_q=checker.final_configuration(...))
    from asp_gym.sim.animation3d import _Tcp

    a = bridge()
    checker = FramesChecker()
    k = checker.table(a).free_variants(0, 1)[0]
    q = checker.final_configuration(a, 1, k)
    above = _Tcp(checker.robot).pose(q)[:3, 3] + (0.0, 0.0, 0.06)  # the gripper's palm over the post's top
    cam = frames_camera(a, aspect=W / H)
    r = SceneRenderer(height=H, width=W)
    try:
        placed, parked = r.render(a, 0b010, q, camera=cam), r.render(a, 0b010, camera=cam)
    finally:
        r.close()
    px = project_points(cam, above[None], H, W)[0]
    assert rgb_at(placed, px).max() < 60 and rgb_at(parked, px).min() > 150  # the black gripper, else the table


def test_the_3d_envs_rgb_array_marks_the_held_beam():
    import gymnasium as gym

    import asp_gym  # noqa: F401  (registers the envs)

    env = gym.make("AssemblySeq3D-v0", render_mode="rgb_array", render_size=(H, W))
    try:
        env.reset(options={"assembly": bridge()})
        _, _, _, _, info = env.step(1)  # a post
        assert info["failure"] is None and info["held"] == ()
        assert held_pixels(env.render()) == 0
        _, _, _, _, info = env.step(0)  # the beam on that post alone: held (its holder then blocks the other post)
        assert info["held"] == (0,)
        assert held_pixels(env.render()) > 200
    finally:
        env.close()
