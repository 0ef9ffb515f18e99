"""Every shipped robot MJCF compiles, steps without warnings and follows the documented conventions."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest

from asp_gym.sim import ROBOTS
from asp_gym.sim.assets import generate_lbr
from asp_gym.sim.robot import ASSETS_DIR

ALL_XML = sorted(ASSETS_DIR.glob("*/*.xml"))
ROBOT_XML = [p for p in ALL_XML if p.name != "scene.xml"]
ARM_JOINTS = [f"joint{i}" for i in range(1, 8)]
FINGERS = ["finger_left", "finger_right"]


def _home(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    return data


def test_assets_found() -> None:
    names = {p.relative_to(ASSETS_DIR).as_posix() for p in ALL_XML}
    assert {
        "kuka_iiwa7/iiwa7.xml",
        "kuka_iiwa7/scene.xml",
        "kuka_iiwa14/iiwa14.xml",
        "kuka_iiwa14/scene.xml",
    } <= names
    for robot in ROBOTS.values():
        assert robot.mjcf_path().is_file()


@pytest.mark.parametrize("path", ALL_XML, ids=lambda p: p.relative_to(ASSETS_DIR).as_posix())
def test_compiles_and_steps_without_warning(path) -> None:
    model = mujoco.MjModel.from_xml_path(str(path))
    data = _home(model)
    q0 = data.qpos.copy()
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert [w.number for w in data.warning] == [0] * len(data.warning)
    assert np.all(np.isfinite(data.qpos))
    # the position servos hold the home pose
    assert np.max(np.abs(data.qpos - q0)) < 1e-3


@pytest.mark.parametrize("path", ROBOT_XML, ids=lambda p: p.name)
def test_servo_tracks_a_step_without_warning(path) -> None:
    model = mujoco.MjModel.from_xml_path(str(path))
    data = _home(model)
    data.ctrl[:7] += np.radians(10.0)
    data.ctrl[7:] = 0.01
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert [w.number for w in data.warning] == [0] * len(data.warning)
    assert np.max(np.abs(data.qpos[:9] - data.ctrl)) < np.radians(0.5)


@pytest.mark.parametrize("path", ROBOT_XML, ids=lambda p: p.name)
def test_loads_as_spec_and_attaches_without_warning(path) -> None:
    robot = mujoco.MjSpec.from_file(str(path))
    assert robot.body("base") is not None
    world = mujoco.MjSpec()
    world.option.integrator = robot.option.integrator
    frame = world.worldbody.add_frame(pos=[0.1, -0.2, 0.0])
    frame.attach_body(robot.body("base"), "r/", "")
    model = world.compile()  # pytest turns any attach UserWarning into an error
    assert model.njnt == 9 and model.body("r/base").jntnum == 0


def _readme_joint_table(readme: str) -> dict[str, tuple[float, float]]:
    """joint name -> (lo, hi) from the README's ``| jointN | ... | lo .. hi | ... |`` rows."""
    out = {}
    for line in readme.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and re.fullmatch(r"joint\d|finger_(left|right)", cells[0]):
            lo, hi = re.fullmatch(r"(-?[\d.]+) \.\. (-?[\d.]+)( m)?", cells[3]).group(1, 2)
            out[cells[0]] = (float(lo), float(hi))
    return out


@pytest.mark.parametrize("path", ROBOT_XML, ids=lambda p: p.name)
def test_joints_match_readme(path) -> None:
    model = mujoco.MjModel.from_xml_path(str(path))
    table = _readme_joint_table((path.parent / "README.md").read_text())
    assert sorted(table) == sorted(ARM_JOINTS + FINGERS)
    for name in ARM_JOINTS:
        j = model.joint(name)
        assert j.type[0] == mujoco.mjtJoint.mjJNT_HINGE and model.jnt_limited[j.id]
        np.testing.assert_allclose(np.degrees(j.range), table[name], atol=1e-9)
    for name in FINGERS:
        j = model.joint(name)
        assert j.type[0] == mujoco.mjtJoint.mjJNT_SLIDE and model.jnt_limited[j.id]
        np.testing.assert_allclose(j.range, table[name], atol=1e-12)
    assert model.nu == 9
    assert sorted(model.joint(model.actuator_trnid[i, 0]).name for i in range(model.nu)) == sorted(
        ARM_JOINTS + FINGERS
    )


@pytest.mark.parametrize("robot", ["iiwa7", "iiwa14"])
def test_kinematic_chain_matches_robot_spec(robot) -> None:
    spec = ROBOTS[robot]
    model = mujoco.MjModel.from_xml_path(str(spec.mjcf_path()))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # qpos0: arm straight up
    d_bs, d_se, d_ew, d_wf = spec.lbr_lengths_m
    heights = {"joint2": d_bs, "joint4": d_bs + d_se, "joint6": d_bs + d_se + d_ew}
    axes = ["z", "y", "z", "-y", "z", "y", "z"]
    unit = {"z": [0, 0, 1], "y": [0, 1, 0], "-y": [0, -1, 0]}
    for name, axis in zip(ARM_JOINTS, axes, strict=True):
        jid = model.joint(name).id
        np.testing.assert_allclose(data.xaxis[jid], unit[axis], atol=1e-12)
        np.testing.assert_allclose(data.xanchor[jid][:2], 0.0, atol=1e-12)
        if name in heights:
            assert data.xanchor[jid][2] == pytest.approx(heights[name], abs=1e-12)
    flange = data.xpos[model.body("gripper").id]
    assert flange[2] == pytest.approx(d_bs + d_se + d_ew + d_wf, abs=1e-12)
    tcp = data.site_xpos[model.site(spec.tool_site).id]
    assert tcp[2] - flange[2] == pytest.approx(spec.tool_length_m, abs=1e-12)
    assert model.body("base").parentid == 0 and model.body("base").jntnum == 0


@pytest.mark.parametrize("path", ROBOT_XML, ids=lambda p: p.name)
def test_geom_classes(path) -> None:
    model = mujoco.MjModel.from_xml_path(str(path))
    primitives = {
        int(t)
        for t in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER)
    }
    static_bodies = {model.body("base").id, model.body("link1").id}
    n_coll = 0
    for g in range(model.ngeom):
        group, body = model.geom_group[g], model.geom_bodyid[g]
        assert group in (2, 3)
        if group == 3:
            n_coll += 1
            assert int(model.geom_type[g]) in primitives
            expected = (0, 0) if body in static_bodies else (1, 0)
            assert (model.geom_contype[g], model.geom_conaffinity[g]) == expected, model.geom(g).name
        else:
            assert (model.geom_contype[g], model.geom_conaffinity[g]) == (0, 0)
    assert n_coll >= 12
    for name in ["base", *[f"link{i}" for i in range(1, 8)], "gripper", "finger_left", "finger_right"]:
        assert model.geom(name).group[0] == 3 and model.body(name) is not None
    for name in ["pad_left", "pad_right"]:
        assert model.geom(name).group[0] == 3
    # realistic link radii
    for i in range(2, 7):
        assert 0.055 <= model.geom(f"link{i}").size[0] <= 0.08


@pytest.mark.parametrize("path", ROBOT_XML, ids=lambda p: p.name)
def test_tcp_frame_and_pads_at_home(path) -> None:
    model = mujoco.MjModel.from_xml_path(str(path))
    data = _home(model)
    site = model.site("tcp")
    assert model.body(site.bodyid[0]).name == "gripper"
    R = data.site_xmat[site.id].reshape(3, 3)
    # home: pointing straight down, x away from the base, y = z cross x
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-5)
    np.testing.assert_allclose(R[:, 0], [1, 0, 0], atol=1e-5)
    np.testing.assert_allclose(np.cross(R[:, 2], R[:, 0]), R[:, 1], atol=1e-12)
    tcp = data.site_xpos[site.id]
    q = {f: data.qpos[model.joint(f).qposadr[0]] for f in FINGERS}
    for finger, sign in (("left", 1.0), ("right", -1.0)):
        gid = model.geom(f"pad_{finger}").id
        centre = R.T @ (data.geom_xpos[gid] - tcp)  # pad centre in the tcp frame
        half = model.geom_size[gid]
        assert tuple(np.round(2 * half * 1000, 9)) == (20.0, 8.0, 14.0)  # mm, x / y / z
        inner_face = centre[1] - sign * half[1]
        assert inner_face == pytest.approx(sign * q[f"finger_{finger}"], abs=1e-9)
        assert centre[0] == pytest.approx(0.0, abs=1e-9) and centre[2] == pytest.approx(0.0, abs=1e-9)
    flange = data.xpos[model.body("gripper").id]
    assert R[:, 2] @ (tcp - flange) == pytest.approx(0.162, abs=1e-9)


@pytest.mark.parametrize("path", ROBOT_XML, ids=lambda p: p.name)
def test_full_opening_is_the_gripper_stroke(path) -> None:
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    for f in FINGERS:
        data.qpos[model.joint(f).qposadr[0]] = model.joint(f).range[1]
    mujoco.mj_kinematics(model, data)
    left, right = (data.geom_xpos[model.geom(f"pad_{s}").id] for s in ("left", "right"))
    gap = np.linalg.norm(left - right) - 2 * model.geom("pad_left").size[1]
    assert gap * 1000 == pytest.approx(ROBOTS["iiwa7"].gripper_max_opening_mm, abs=1e-9)
    assert math.isclose(gap, 0.085, abs_tol=1e-12)


def test_shipped_xml_is_generator_output() -> None:
    for params in (generate_lbr.IIWA7, generate_lbr.IIWA14):
        folder = ASSETS_DIR / f"kuka_{params.name}"
        assert (folder / f"{params.name}.xml").read_text() == generate_lbr.robot_xml(params)
        assert (folder / "scene.xml").read_text() == generate_lbr.scene_xml(params)
