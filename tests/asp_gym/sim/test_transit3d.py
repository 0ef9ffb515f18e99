"""The transit's speed bound (asp_gym.sim.transit3d.LinkBounds): no point of the arm, gripper or held part moves
farther than ``V h + Q h^2 / 2`` within ``h`` of a sample, measured densely along real transits."""

import mujoco
import numpy as np
import pytest

from asp_gym.sim.checker3d import FramesChecker, poses_of
from asp_gym.sim.scene3d import set_held
from asp_gym.sim.transit3d import LinkBounds, pair_rates


@pytest.fixture(scope="module")
def checker():
    return FramesChecker("iiwa7")


def _points(m, d, geoms):
    """World points on every geom (boxes: corners; others: the ends of their local axes) (G * 8, 3)."""
    out = []
    for g in geoms:
        half = m.geom_aabb[g, 3:]
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
        else:
            local = np.vstack([np.eye(3) * half, -np.eye(3) * half, np.zeros((2, 3))])
        out.append(d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T)
    return np.concatenate(out)


def test_no_point_outruns_the_bound_along_generated_transits(checker):
    from asp_gym.generator3d import FrameGenerator

    a = FrameGenerator(min_parts=6, max_parts=6).sample(np.random.default_rng(4))
    f = checker.facts(a)
    poses = poses_of(a)
    sc, where = checker._full_scene(poses)
    m, d = sc.model, sc.data
    checked = tight = 0
    for p, k in np.argwhere(f.reachable)[:6]:
        st = checker._solve(poses[p])[k]
        set_held(sc, where[(int(p), int(k))])
        dq = st.q[0] - checker.home_q
        R = checker._R.copy()
        R[7] = np.maximum(R[7], checker._R_tcp + st.held_reach)
        P = R.copy()
        P[7, 6] = max(checker._hand_from_tcp, st.held_reach)
        lb = LinkBounds(sc, dq, R, P)
        s = np.linspace(0.0, 1.0, 401)
        pos, V = [], []
        for si in s:
            d.qpos[sc.arm_qpos] = checker.home_q + si * dq
            d.qpos[sc.finger_qpos] = st.hold
            mujoco.mj_kinematics(m, d)
            pos.append(_points(m, d, lb.geoms))
            V.append(lb.rate_now())
        pos, V = np.array(pos), np.array(V)
        for i in range(len(s) - 1):
            h = s[i + 1:i + 81] - s[i]
            moved = np.linalg.norm(pos[i + 1:i + 81] - pos[i], axis=2).max(axis=1)
            assert (moved <= V[i] * h + lb.Q * h**2 / 2 + 1e-9).all(), (int(p), int(k), s[i])
        checked += 1
        tight += float(np.median(V)) < float(pair_rates(R, dq).max())  # tighter than the straight-arm bound
    assert checked >= 4 and tight == checked


def test_contacts_on_the_line_equal_those_at_its_joints(checker):
    from asp_gym.generator3d import FrameGenerator
    from asp_gym.sim.transit3d import Probe

    a = FrameGenerator(min_parts=5, max_parts=5).sample(np.random.default_rng(3))
    f = checker.facts(a)
    poses = poses_of(a)
    sc, where = checker._full_scene(poses)
    p, k = (int(i) for i in np.argwhere(f.reachable)[0])
    st = checker._solve(poses[p])[k]
    set_held(sc, where[(p, k)])
    q0, dq = checker.home_q, st.q[0] - checker.home_q
    probe = Probe(sc, st.hold)
    s = np.linspace(0.0, 1.0, 9).tolist()
    want = []
    for si in s:  # the distances are a view of MuJoCo's contacts: copied before the next call
        w = probe.at(q0 + si * dq)
        want.append(w and (w[0], w[1].copy()))
    assert sum(w is not None for w in want) >= 3
    for arm in (sc.arm_index, np.arange(7)[sc.arm_index]):  # joints written in place, and by an index array
        probe.arm = arm
        line = probe.on_line(q0, dq)
        for si, w in zip(s, want, strict=True):
            got = line(si)
            assert (got is None) == (w is None)
            if w is not None:
                assert np.array_equal(got[0], w[0]) and np.array_equal(got[1], w[1])
            assert np.array_equal(sc.data.qpos[sc.arm_qpos], q0 + si * dq)
