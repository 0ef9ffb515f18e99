"""The 3D level's MuJoCo facts: known answers (the bracket's L, holders, slide-in sides) and agreement of the
cached facts with the direct check on random states."""

import numpy as np
import pytest

from asp_gym.sim.checker3d import FramesChecker
from asp_gym.sim.motion3d import PartPose


def _box(box, ptype=0, local_y_axis=1):
    return PartPose(ptype, box, (box,), local_y_axis)


# a bracket right of a short profile, standing leg on its far side (+y), foot flat on the table
_BRACKET_L = PartPose(2, (490, 510, 10, 30, 0, 20), ((490, 510, 10, 30, 0, 3), (490, 510, 27, 30, 0, 20)), 0)
_BRACKET_BOX = _box((490, 510, 10, 30, 0, 20), ptype=2, local_y_axis=0)
_PROFILE = _box((470, 530, -10, 10, 0, 20))


@pytest.fixture(scope="module")
def checker():
    return FramesChecker("iiwa7")


def _names(facts, a, mask):
    return {n for n, m in zip(facts.variant_names[a], mask, strict=False) if m}


def test_bracket_as_an_l_frees_the_finger_beside_it(checker):
    as_l = checker.facts([_PROFILE, _BRACKET_L])
    as_box = checker.facts([_PROFILE, _BRACKET_BOX])
    centre = {n for n in _names(as_l, 0, as_l.reachable[0]) if "+0" in n}
    assert centre, "a centred top-down grasp of the profile must be reachable"
    for k, n in enumerate(as_l.variant_names[0]):
        if n in centre:
            assert as_box.blocked_by[0, k] & 0b10, n  # the pad enters the 20 mm box ...
            assert not as_l.blocked_by[0, k] & 0b10, n  # ... but not the L's empty quadrant


def test_a_part_inside_a_holder_column_is_holder_blocked(checker):
    lower = _box((470, 530, -10, 10, 0, 20))
    upper = _box((470, 530, -10, 10, 20, 40))
    f = checker.facts([lower, upper])
    assert f.reachable[1].any()
    assert all(f.holder_blocked[1, k] & 0b01 for k in np.flatnonzero(f.reachable[1]))
    assert not f.blocked_by[1][f.reachable[1]].any()


def test_slide_in_blocked_on_its_approach_side_only(checker):
    part = _box((520, 580, -10, 10, 100, 120))
    wall = _box((520, 580, 10, 30, 100, 120))  # flush on the +y side
    f = checker.facts([part, wall])
    plus = [k for k, n in enumerate(f.variant_names[0]) if n.startswith("+y") and f.reachable[0, k]]
    minus = [k for k, n in enumerate(f.variant_names[0]) if n.startswith("-y") and f.reachable[0, k]]
    assert plus and minus
    assert all(f.blocked_by[0, k] & 0b10 for k in plus)
    assert not any(f.blocked_by[0, k] & 0b10 for k in minus)


def test_self_collision_and_table_make_low_slide_ins_unreachable(checker):
    f = checker.facts([_PROFILE])
    assert not any(f.reachable[0, k] for k, n in enumerate(f.variant_names[0]) if not n.startswith("top"))


def test_direct_check_agrees_with_the_facts_on_random_states(checker):
    layout = [
        _box((520, 580, -10, 10, 100, 120)),
        _box((520, 580, 10, 30, 100, 120)),
        _box((540, 560, -10, 10, 0, 100), ptype=3),
        _box((470, 530, -40, -20, 0, 20)),
        _BRACKET_L,
    ]
    f = checker.facts(layout)
    rng = np.random.default_rng(7)
    n = len(layout)
    for _ in range(6):
        a = int(rng.integers(n))
        placed = [j for j in range(n) if j != a and rng.random() < 0.5]
        holders = [j for j in placed if rng.random() < 0.5]
        d = checker.check_direct(layout, placed, a, holders)
        s = sum(1 << j for j in placed)
        h = sum(1 << j for j in holders)
        K = len(f.variant_names[a])
        free = tuple(k for k in range(K) if f.reachable[a, k] and not f.blocked_by[a, k] & s
                     and not f.holder_blocked[a, k] & h)
        assert d.free_variants == free, (a, placed, holders)
        blockers = set()
        held_by = set()
        for k in range(K):
            if f.reachable[a, k]:
                blockers |= {j for j in placed if f.blocked_by[a, k] >> j & 1}
                held_by |= {j for j in holders if f.holder_blocked[a, k] >> j & 1}
        assert set(d.blocking_parts) == blockers and set(d.holder_parts) == held_by, (a, placed, holders)


def test_motion_ends_at_the_final_configuration(checker):
    layout = [_PROFILE]
    k = int(np.flatnonzero(checker.facts(layout).reachable[0])[0])
    mo = checker.motion(layout, 0, k)
    assert np.allclose(mo.q[0], checker.home_q)
    fin = checker.final_configuration(layout, 0, k)
    i = mo.phase.index("release") - 1
    assert np.allclose(mo.q[i], fin[:7]) and np.isclose(mo.fingers[i], fin[7])
    assert mo.phase[-1] == "retreat" and not mo.held[-1]


def _frame():
    from asp_gym.assembly3d import Assembly3D, Part3D
    from asp_gym.parts import PartType

    return Assembly3D((
        Part3D(PartType.POST, 500, -60, 50, (0, 1, 0)),
        Part3D(PartType.POST, 500, 60, 50, (0, 1, 0)),
        Part3D(PartType.LONG_PROFILE, 500, 0, 110, (0, 0, 1)),
        Part3D(PartType.SHORT_PROFILE, 630, 0, 10),
        Part3D(PartType.ANGLE_BRACKET, 520, -60, 10),
    ))


def test_table_of_a_real_frame(checker):
    from asp_gym.core3d import FramesValidityTable

    a = _frame()
    t = checker.table(a, hold_budget=1)
    assert isinstance(t, FramesValidityTable) and t.level == "frames3d" and t.hold_budget == 1
    n = a.num_parts
    assert t.reachable.shape[0] == n and t.reachable.shape == t.blocked_by.shape == t.holder_blocked.shape
    touching = np.asarray(a.touching)
    assert all(((int(t.neighbours[i]) >> j) & 1) == touching[i, j] for i in range(n) for j in range(n))
    assert list(t.grounded) == [bool(a.on_table[i]) and a.parts[i].type != 2 for i in range(n)]
    assert t.reachable.any(axis=1).all()
    # the beam rests on the posts: inside both posts' holder columns
    beam = next(i for i, p in enumerate(a.parts) if p.type == 1)
    posts = [i for i, p in enumerate(a.parts) if p.type == 3]
    for k in np.flatnonzero(t.reachable[beam]):
        assert all(int(t.holder_blocked[beam, k]) >> h & 1 for h in posts)


def test_direct_check_with_the_rule_s_holders_agrees_with_the_table(checker):
    from asp_gym.core import parts_from_state

    a = _frame()
    t = checker.table(a)
    n = a.num_parts
    rng = np.random.default_rng(3)
    for _ in range(6):
        target = int(rng.integers(n))
        s = sum(1 << j for j in range(n) if j != target and rng.random() < 0.6)
        holders = parts_from_state(t.stability.holder_parts(s))
        d = checker.check_direct(a, parts_from_state(s), target, holders)
        h = sum(1 << j for j in holders)
        free = tuple(k for k in range(t.reachable.shape[1]) if t.reachable[target, k]
                     and not t.blocked_by[target, k] & s and not t.holder_blocked[target, k] & h)
        assert d.free_variants == free, (target, s, holders)



def test_direct_check_agrees_on_generated_frames(checker):
    from asp_gym.core import parts_from_state
    from asp_gym.generator3d import FrameGenerator

    rng = np.random.default_rng(11)
    gen = FrameGenerator(min_parts=5, max_parts=7)
    for _ in range(2):
        a = gen.sample(rng)
        t = checker.table(a)
        n = a.num_parts
        for _ in range(4):
            target = int(rng.integers(n))
            s = sum(1 << j for j in range(n) if j != target and rng.random() < 0.6)
            holders = [j for j in parts_from_state(s) if rng.random() < 0.4]
            d = checker.check_direct(a, parts_from_state(s), target, holders)
            h = sum(1 << j for j in holders)
            free = tuple(k for k in range(t.reachable.shape[1]) if t.reachable[target, k]
                         and not t.blocked_by[target, k] & s and not t.holder_blocked[target, k] & h)
            assert d.free_variants == free, (a.to_json(), target, s, holders)


@pytest.mark.parametrize(("size", "seed"), [(7, 5), (9, 8)])
def test_transit_misses_no_contact_of_a_dense_uniform_sampling(checker, size, seed):
    from asp_gym.generator3d import FrameGenerator
    from asp_gym.sim.checker3d import poses_of
    from asp_gym.sim.scene3d import set_held

    a = FrameGenerator(min_parts=size, max_parts=size).sample(np.random.default_rng(seed))
    f = checker.facts(a)
    poses = poses_of(a)
    n = len(poses)
    sc, where = checker._full_scene(poses)
    dense = np.linspace(0.0, 1.0, 801)
    checked = 0
    for p in range(n):
        own = sc.part_geoms[p] + [sc.holder_geoms[p]]
        sc.model.geom_conaffinity[own] = 0
        for k in np.flatnonzero(f.reachable[p]):
            st = checker._solve(poses[p])[k]
            set_held(sc, where[(p, int(k))])
            dq = st.q[0] - checker.home_q
            hit = set()
            for s in dense:
                terminal, own3, dist, _ = checker._contacts(sc, checker.home_q + s * dq, st.hold, 0.0)
                assert not terminal, (p, k, s)  # reachable: no table or self contact anywhere
                hit |= set((own3[dist < 0.0] - 3).tolist())
            facts_hit = {j for j in range(n) if f.blocked_by[p, k] >> j & 1}
            facts_hit |= {n + h for h in range(n) if f.holder_blocked[p, k] >> h & 1}
            assert hit <= facts_hit, (p, int(k), hit - facts_hit)
            checked += 1
        sc.model.geom_conaffinity[own] = 1
    assert checked > 5
