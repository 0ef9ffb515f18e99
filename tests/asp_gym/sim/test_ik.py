"""Top-down IK (asp_gym/sim/ik.py): accuracy checked by MuJoCo FK, limits, reach, refinement, descents, robot
registry. Its parts: test_arm_kinematics.py, test_lbr_closed_form.py, test_dls.py, test_rotations.py."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from asp_gym.errors import InvalidRobotError
from asp_gym.sim import ROBOTS, IKResult, RobotSpec, TopDownIK, get_robot
from asp_gym.sim.rotations import topdown_rotation

TABLE_Z = 0.012  # tcp height of a grasp near the table [m]


@pytest.fixture(scope="module")
def ik7() -> TopDownIK:
    return TopDownIK("iiwa7")


def _ring(radius, azimuth, z=TABLE_Z, centre=(0.0, 0.0)):
    radius, azimuth = np.broadcast_arrays(np.asarray(radius, float), np.asarray(azimuth, float))
    return np.stack(
        [
            centre[0] + radius * np.cos(azimuth),
            centre[1] + radius * np.sin(azimuth),
            np.full(radius.shape, z),
        ],
        -1,
    )


def _independent_fk(robot: RobotSpec, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool pose from the robot MJCF compiled on its own (base at the origin, yaw 0)."""
    assert robot.base_pos_m == (0.0, 0.0, 0.0) and robot.base_yaw_deg == 0.0
    model = mujoco.MjModel.from_xml_path(str(robot.mjcf_path()))
    data = mujoco.MjData(model)
    adr = [model.joint(j).qposadr[0] for j in robot.arm_joints]
    sid = model.site(robot.tool_site).id
    pos, mat = [], []
    for qi in q:
        data.qpos[adr] = qi
        mujoco.mj_kinematics(model, data)
        pos.append(data.site_xpos[sid].copy())
        mat.append(data.site_xmat[sid].reshape(3, 3).copy())
    return np.array(pos), np.array(mat)


def _angle(Ra, Rb):
    c = (np.trace(np.swapaxes(Ra, -1, -2) @ Rb, axis1=-2, axis2=-1) - 1) / 2
    return np.arccos(np.clip(c, -1, 1))


def test_random_reachable_targets(ik7) -> None:
    rng = np.random.default_rng(7)
    n = 300
    targets = _ring(rng.uniform(0.45, 0.75, n), rng.uniform(-np.pi, np.pi, n), rng.uniform(0.01, 0.2, n))
    yaws = rng.uniform(-np.pi, np.pi, n)
    res = ik7.solve(targets, yaws)
    assert isinstance(res, IKResult)
    assert res.q.shape == (n, 7) and res.ok.shape == res.pos_err_m.shape == res.rot_err_rad.shape == (n,)
    assert res.q.dtype == np.float64 and res.ok.dtype == bool
    assert res.ok.all()
    lo, hi = ik7.joint_limits.T
    assert np.all((res.q >= lo) & (res.q <= hi))
    # errors re-measured independently with MuJoCo on the robot's own model
    pos, mat = _independent_fk(ik7.robot, res.q)
    assert np.max(np.linalg.norm(pos - targets, axis=1)) <= 1e-4
    assert np.max(_angle(mat, topdown_rotation(yaws))) <= 1e-3
    np.testing.assert_allclose(res.pos_err_m, np.linalg.norm(pos - targets, axis=1), atol=1e-9)
    # the closed form solves nearly all of them exactly, joint3 = 0
    cf = res.branch >= 0
    assert cf.mean() > 0.98
    assert np.all(res.q[cf, 2] == 0.0) and np.max(res.pos_err_m[cf]) < 1e-9


def test_tcp_convention(ik7) -> None:
    yaw = 0.3
    res = ik7.solve(np.array([[0.55, 0.1, 0.05]]), np.array([yaw]))
    _, mat = ik7.fk(res.q[0])
    np.testing.assert_allclose(mat[:, 2], [0, 0, -1], atol=1e-6)  # approach down
    np.testing.assert_allclose(mat[:, 0], [math.cos(yaw), math.sin(yaw), 0], atol=1e-6)
    np.testing.assert_allclose(mat[:, 1], [math.sin(yaw), -math.cos(yaw), 0], atol=1e-6)  # closing


def test_reach_band_iiwa7(ik7) -> None:
    radii = np.array([0.40, 0.45, 0.55, 0.65, 0.75, 0.79])
    az = np.radians(np.arange(-180, 180, 15.0))
    A, Rr = np.meshgrid(az, radii, indexing="ij")
    res = ik7.solve(_ring(Rr, A), A)  # yaw = azimuth: gripper x radial
    assert res.ok.all()
    res0 = ik7.solve(_ring(radii, 0.0), np.zeros_like(radii))  # on +x, yaw 0
    assert res0.ok.all()
    # any yaw, on a 30-deg grid, within the band
    yaws = np.radians(np.arange(-180, 180, 30.0))
    A, Y, Rr = np.meshgrid(az, yaws, radii[1:-1], indexing="ij")
    assert ik7.solve(_ring(Rr, A), Y).ok.all()


@pytest.mark.parametrize("radius", [0.30, 1.0, 1.5])
def test_out_of_reach(ik7, radius) -> None:
    az = np.radians(np.arange(0, 360, 45.0))
    res = ik7.solve(_ring(radius, az), az)
    assert not res.ok.any()
    lo, hi = ik7.joint_limits.T
    assert np.all((res.q >= lo) & (res.q <= hi))  # best effort, still within limits
    assert np.all(res.pos_err_m > 1e-4)


def test_iiwa14_reaches_further(ik7) -> None:
    ik14 = TopDownIK("iiwa14")
    far = _ring(0.81, 0.0)[None]
    assert ik14.solve(far, [0.0]).ok.all()
    assert not ik7.solve(far, [0.0]).ok.any()


def test_offset_robot_reach_is_shifted(ik7) -> None:
    offset = get_robot("iiwa7_offset")
    assert offset.base_pos_m == (-0.15, 0.30, 0.0)
    ik_off = TopDownIK(offset)
    rng = np.random.default_rng(11)
    rel = _ring(rng.uniform(0.30, 0.95, 200), rng.uniform(-np.pi, np.pi, 200))
    yaws = rng.uniform(-np.pi, np.pi, 200)
    shift = np.array([-0.15, 0.30, 0.0])
    a, b = ik7.solve(rel, yaws), ik_off.solve(rel + shift, yaws)
    np.testing.assert_array_equal(a.ok, b.ok)
    np.testing.assert_allclose(a.q, b.q, atol=1e-9)
    assert 0 < a.ok.sum() < 200
    # a point the origin robot reaches (0.76 m) that the offset robot does not (1.04 m from its base)
    p = np.array([[0.70, -0.30, TABLE_Z]])
    assert ik7.solve(p, [0.0]).ok[0] and not ik_off.solve(p, [0.0]).ok[0]


def test_base_yaw() -> None:
    robot = get_robot("iiwa7").with_base((0.2, -0.1, 0.0), 90.0)
    ik = TopDownIK(robot)
    p = np.array([[0.2, 0.5, 0.03]])  # 0.6 m along the turned base's x axis
    res = ik.solve(p, [0.4])
    assert res.ok[0] and res.branch[0] == 0


def test_dls_fallback_generic_robot() -> None:
    """Without lbr_lengths_m the solver is pure DLS from the home seed, still within tolerance."""
    generic = dataclasses.replace(get_robot("iiwa7"), name="iiwa7_generic", lbr_lengths_m=None)
    ik = TopDownIK(generic)
    rng = np.random.default_rng(2)
    targets = _ring(rng.uniform(0.45, 0.7, 12), rng.uniform(-2.5, 2.5, 12), 0.05)
    yaws = rng.uniform(-np.pi, np.pi, 12)
    res = ik.solve(targets, yaws)
    assert res.ok.mean() >= 0.9
    assert np.all(res.branch == -1)
    assert np.all(res.pos_err_m[res.ok] <= 1e-4) and np.all(res.rot_err_rad[res.ok] <= 1e-3)


def test_dls_fixes_wrong_lengths() -> None:
    """A closed form built on slightly wrong lengths is caught by MuJoCo and refined by DLS."""
    wrong = dataclasses.replace(get_robot("iiwa7"), lbr_lengths_m=(0.342, 0.4, 0.4, 0.126))
    ik = TopDownIK(wrong)
    targets = _ring([0.5, 0.6, 0.7], [0.0, 1.0, -1.0])
    res = ik.solve(targets, [0.2, 0.4, -0.3])
    assert res.ok.all() and np.all(res.branch == -1)
    assert TopDownIK(wrong, refine=False).solve(targets, [0.2, 0.4, -0.3]).ok.sum() == 0


def test_yaw_gap_is_filled_by_refinement() -> None:
    """Yaw = azimuth + 180 deg straight ahead needs joint7 beyond 175 deg with joint3 = 0."""
    target, yaw = _ring(0.6, 0.0)[None], [math.pi]
    assert not TopDownIK("iiwa7", refine=False).solve(target, yaw).ok[0]
    res = TopDownIK("iiwa7").solve(target, yaw)
    assert res.ok[0] and res.branch[0] == -1 and res.q[0, 2] != 0.0


def test_solve_descent_is_continuous(ik7) -> None:
    z = np.linspace(TABLE_Z + 0.15, TABLE_Z, 16)
    for radius, az, yaw in [(0.5, 0.3, 0.3), (0.7, -2.0, 1.0), (0.6, 2.9, -0.5), (0.45, 0.0, 3.1)]:
        path = np.stack([np.full(16, radius * math.cos(az)), np.full(16, radius * math.sin(az)), z], -1)
        res = ik7.solve_descent(path, yaw)
        assert res.q.shape == (16, 7) and res.ok.shape == (16,)
        assert res.ok.all(), (radius, az, yaw)
        assert np.max(np.abs(np.diff(res.q, axis=0))) < np.radians(3.0)
        assert np.all(res.pos_err_m <= 1e-4) and np.all(res.rot_err_rad <= 1e-3)


def test_solve_descent_one_branch_and_batch(ik7) -> None:
    rng = np.random.default_rng(4)
    N, P = 6, 10
    xy = _ring(rng.uniform(0.45, 0.75, N), rng.uniform(-np.pi, np.pi, N))[:, :2]
    z = np.linspace(0.16, TABLE_Z, P)
    paths = np.concatenate([np.repeat(xy[:, None], P, 1), np.broadcast_to(z[None, :, None], (N, P, 1))], -1)
    yaws = rng.uniform(-np.pi, np.pi, N)
    batch = ik7.solve_descent(paths, yaws)
    assert batch.q.shape == (N, P, 7)
    for n in range(N):
        single = ik7.solve_descent(paths[n], float(yaws[n]))
        np.testing.assert_allclose(single.q, batch.q[n])
        np.testing.assert_array_equal(single.ok, batch.ok[n])
        if single.ok.all() and (single.branch >= 0).all():
            assert len(set(single.branch.tolist())) == 1


def test_solve_descent_reports_per_pose(ik7) -> None:
    # a path that leaves the reach: the last poses are too far out
    x = np.linspace(0.70, 0.86, 9)
    path = np.stack([x, np.zeros_like(x), np.full_like(x, TABLE_Z)], -1)
    res = ik7.solve_descent(path, 0.0)
    assert res.ok[0] and not res.ok[-1]
    assert np.all(np.diff(res.ok.astype(int)) <= 0)  # ok, then not ok


def test_exposed_model_data_is_the_kinematics(ik7) -> None:
    kin = ik7.kinematics
    assert (ik7.model, ik7.data, ik7.site_id) == (kin.model, kin.data, kin.site_id)
    for name in ("joint_limits", "arm_qpos_adr", "arm_dof_adr", "finger_qpos_adr", "home_q"):
        assert getattr(ik7, name) is getattr(kin, name), name


# ---------------------------------------------------------------- registry and validation


def test_registry() -> None:
    assert {"iiwa7", "iiwa7_offset", "iiwa14"} <= set(ROBOTS)
    assert get_robot(None) is ROBOTS["iiwa7"] and get_robot("iiwa14").name == "iiwa14"
    spec = ROBOTS["iiwa7"]
    assert get_robot(spec) is spec
    assert spec.base_pos_m == (0.0, 0.0, 0.0) and spec.base_yaw_deg == 0.0
    assert spec.gripper_max_opening_mm == 85.0 and spec.tool_site == "tcp"
    assert spec.mjcf_path().is_absolute() and not spec.mjcf.startswith("/")
    for robot in ROBOTS.values():
        robot.load_spec()


def test_unknown_robot_name() -> None:
    with pytest.raises(InvalidRobotError, match="iiwa7_offset"):
        get_robot("ur5")
    with pytest.raises(InvalidRobotError, match="unknown robot 'ur5'"):
        TopDownIK("ur5")


def test_bad_mjcf_path() -> None:
    with pytest.raises(InvalidRobotError, match="mjcf file not found"):
        RobotSpec(name="broken", mjcf="kuka_iiwa7/missing.xml")


def test_missing_joint_or_site() -> None:
    base = get_robot("iiwa7")
    bad_joint = dataclasses.replace(base, arm_joints=(*base.arm_joints[:6], "joint8"))
    with pytest.raises(InvalidRobotError, match="no joint named 'joint8'"):
        TopDownIK(bad_joint)
    with pytest.raises(InvalidRobotError, match="no site named 'flange'"):
        dataclasses.replace(base, tool_site="flange").load_spec()
    with pytest.raises(InvalidRobotError, match="must be a slide joint"):
        dataclasses.replace(base, finger_joints=("joint1", "finger_right")).load_spec()
    with pytest.raises(InvalidRobotError, match="7 names"):
        dataclasses.replace(base, arm_joints=base.arm_joints[:6])
