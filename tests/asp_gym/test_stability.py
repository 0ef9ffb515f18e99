import pickle

import numpy as np
import pytest
from frames_tables import TABLE, bridge, free_table, make_facts, random_table
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from asp_gym import FailureReason
from asp_gym.assembly3d import Assembly3D, Part3D
from asp_gym.parts import PartType
from asp_gym.stability import StabilityFacts, point_in_hull, stability_facts


def test_point_in_hull_margin_is_inside():
    square = [(0.0, 0.0), (20.0, 0.0), (20.0, 20.0), (0.0, 20.0)]
    assert point_in_hull(10, 10, square, 0.5)
    assert point_in_hull(19.4, 10, square, 0.5)
    assert not point_in_hull(19.6, 10, square, 0.5)  # inside the square, but within the margin
    assert not point_in_hull(25, 10, square, 0.0)
    # Two patches far apart: the hull bridges them.
    two = square + [(100.0, 0.0), (120.0, 0.0), (120.0, 20.0), (100.0, 20.0)]
    assert point_in_hull(60, 10, two, 0.5)
    assert not point_in_hull(60, 25, two, 0.5)
    # No area: no point is inside.
    assert not point_in_hull(5, 0, [(0.0, 0.0), (10.0, 0.0)], 0.0)
    assert not point_in_hull(0, 0, [], 0.0)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 40), st.integers(0, 40)), min_size=3, max_size=12),
       st.integers(-5, 45), st.integers(-5, 45), st.sampled_from([0.0, 0.5, 2.0]))
def test_point_in_hull_agrees_with_scipy(points, x, y, eps):
    pts = [(float(a), float(b)) for a, b in points]
    arr = np.array(pts)
    centred = arr - arr.mean(axis=0)
    if len(set(points)) < 3 or np.linalg.matrix_rank(centred) < 2:
        assert not point_in_hull(x, y, pts, eps)
        return
    eq = ConvexHull(arr).equations  # a x + b y + c <= 0 inside, (a, b) unit
    dist = -(eq[:, :2] @ np.array([x, y], dtype=float) + eq[:, 2])
    if abs(dist.min() - eps) > 1e-9:  # away from the boundary of the test
        assert point_in_hull(x, y, pts, eps) == bool(dist.min() >= eps)


def test_single_off_centre_support_is_held_and_centred_is_stable():
    # Post 0 on the table (x 0-20); profile 1 on its top from x 0 to 100 (COM at x 50), profile 2 centred.
    facts = make_facts([0.035, 0.035, 0.035], [(10, 10), (50, 10), (10, 10)],
                       patches={(0, TABLE): (0, 20, 0, 20), (1, 0): (0, 20, 0, 20), (2, 0): (0, 20, 0, 20)})
    assert facts.num_held(0b001) == 0
    assert facts.held_parts(0b011) == 0b010 and facts.holder_parts(0b011) == 0b010 and facts.num_held(0b011) == 1
    assert facts.num_held(0b101) == 0
    # Without the post under it, even the centred profile has no support.
    assert facts.held_parts(0b100) == 0b100
    assert facts.hold_state(0b011).held_clusters == (0b010,)


def test_resting_on_a_held_part_counts_as_support():
    # Profile 1 rests only on profile 0, which has no support: 0 is held, 1 stands on it.
    facts = make_facts([0.035, 0.035], [(10, 10), (10, 10)], patches={(1, 0): (0, 20, 0, 20)})
    assert facts.held_parts(0b11) == 0b01
    assert facts.held_parts(0b10) == 0b10


def test_bridge_clusters_and_holder_grips_the_heaviest_part_off_the_table():
    facts = bridge().stability
    assert facts.clusters(0b11111) == (0b11111,)
    assert facts.clusters(0b00111) == (0b001, 0b010, 0b100)  # no bracket: three separate bodies
    assert facts.clusters(0b01111) == (0b1101, 0b0010)
    assert facts.num_held(0b00011) == 0
    assert facts.num_held(0b01001) == 0  # a bracket bolted to a post stands with it
    assert facts.held_parts(0b00111) == 0b00100  # the beam alone between the posts' sides
    hs = facts.hold_state(0b01111)  # post 0, bracket 3 and the beam: one body cantilevered off post 0
    assert hs.held_parts == 0b01101 and hs.num_held == 1
    assert hs.holder_parts == 0b00100  # the beam: the heaviest part off the table (post 0 is heavier but stands)
    assert facts.num_held(0b11111) == 0  # bolted to both posts: stands


def test_holder_tie_takes_lowest_index():
    facts = make_facts([0.02, 0.035, 0.035], [(0, 0), (50, 0), (80, 0)], brackets=(0,),
                       touching=[(0, 1), (0, 2)])
    assert facts.holder_parts(0b111) == 0b010
    assert facts.holder_parts(0b110) == 0b110  # two separate bodies, each held


def test_roundtrip_pickle_eq():
    facts = random_table(np.random.default_rng(3), 6).stability
    again = StabilityFacts.from_arrays(facts.to_arrays())
    assert again == facts and hash(again) == hash(facts)
    restored = pickle.loads(pickle.dumps(facts))
    assert restored == facts
    assert [restored.held_parts(s) for s in range(64)] == [facts.held_parts(s) for s in range(64)]
    other = StabilityFacts.from_arrays({**facts.to_arrays(), "eps_mm": np.asarray(1.0)})
    assert other != facts


def test_bad_shapes_raise():
    facts = make_facts([0.1, 0.1], [(0, 0), (1, 1)])
    arrays = facts.to_arrays()
    with pytest.raises(ValueError, match="patches"):
        StabilityFacts.from_arrays({**arrays, "patches": np.zeros((2, 2, 1, 4))})
    with pytest.raises(ValueError, match="com"):
        StabilityFacts.from_arrays({**arrays, "com": np.zeros((2, 2))})
    with pytest.raises(ValueError):
        facts.mass[0] = 1.0  # read-only


def _reference_held(facts: StabilityFacts, state: int) -> tuple[int, int, int]:
    """(held_parts, holder_parts, num_held) by scipy: connected components and ConvexHull equations."""
    from scipy.sparse.csgraph import connected_components

    n = facts.num_parts
    placed = [i for i in range(n) if (state >> i) & 1]
    adj = np.array([[bool((int(facts.joins[i]) >> j) & 1) for j in placed] for i in placed]).reshape(len(placed), -1)
    _, labels = connected_components(adj, directed=False)
    held = holders = count = 0
    for label in sorted(set(labels.tolist()), key=lambda c: placed[labels.tolist().index(c)]):
        members = [placed[k] for k in range(len(placed)) if labels[k] == label]
        outside = [j for j in range(n) if (state >> j) & 1 and j not in members] + [n]
        rects = facts.patches[members][:, outside].reshape(-1, 4)
        rects = rects[~np.isnan(rects[:, 0])]
        corners = np.concatenate([rects[:, [0, 2]], rects[:, [1, 2]], rects[:, [1, 3]], rects[:, [0, 3]]])
        m = facts.mass[members]
        com = (m[:, None] * facts.com[members, :2]).sum(axis=0) / m.sum()
        stable = False
        if len(corners) and np.linalg.matrix_rank(corners - corners.mean(axis=0)) == 2:
            eq = ConvexHull(corners).equations
            stable = bool((-(eq[:, :2] @ com + eq[:, 2]) >= facts.eps_mm - 1e-9).all())
        if not stable:
            count += 1
            held |= sum(1 << i for i in members)
            on_table = [not np.isnan(facts.patches[i, n]).all() for i in range(n)]
            holders |= 1 << min(members, key=lambda i: (on_table[i], -facts.mass[i], i))  # off the table first
    return held, holders, count


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 6))
def test_rule_agrees_with_a_scipy_reference(seed, n):
    loaded = random_table(np.random.default_rng(seed), n).stability
    facts = StabilityFacts.from_arrays(loaded.to_arrays() | {"pass_loads": np.asarray(False)})  # own weight only
    for s in range(1, 1 << n):
        hs = facts.hold_state(s)
        assert (hs.held_parts, hs.holder_parts, hs.num_held) == _reference_held(facts, s)


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 6))
def test_rule_with_loads_agrees_with_an_independent_reference(seed, n):
    from tests._support.load_reference import load_aware_held

    facts = random_table(np.random.default_rng(seed), n).stability
    assert facts.pass_loads
    for s in range(1, 1 << n):
        assert facts.held_parts(s) == load_aware_held(facts, s)


def test_loads_on_generated_frames_agree_with_the_reference():
    from asp_gym.generator3d import FrameGenerator
    from tests._support.load_reference import load_aware_held

    gen, rng = FrameGenerator(min_parts=3, max_parts=12), np.random.default_rng(1)
    for _ in range(40):
        a = gen.sample(rng)
        facts = stability_facts(a)
        for s in rng.integers(1, 1 << a.num_parts, size=60).tolist():
            assert facts.held_parts(s) == load_aware_held(facts, s)


# ---------------------------------------------------------------------------------------- real assemblies
def _post(x, y=0.0):
    return Part3D(PartType.POST, x, y, 50.0, (0, 1, 0))  # standing: 20 x 20 x 100, on the table


def test_facts_of_a_profile_off_centre_on_a_post():
    a = Assembly3D([_post(500), Part3D(PartType.SHORT_PROFILE, 520, 0, 110)])  # x 490-550 on the post's top
    facts = stability_facts(a)
    assert facts.mass.tolist() == pytest.approx([0.035, 0.021])
    assert facts.com[1].tolist() == pytest.approx([520, 0, 110])
    assert facts.joins.tolist() == [0, 0] and not facts.is_bracket.any()
    assert facts.patches.shape == (2, 3, 1, 4)
    assert facts.patches[0, 2, 0].tolist() == [490, 510, -10, 10]  # the post on the table
    assert facts.patches[1, 0, 0].tolist() == [490, 510, -10, 10]  # the profile on the post
    assert np.isnan(facts.patches[0, 1]).all() and np.isnan(facts.patches[1, 2]).all()
    assert facts.held_parts(0b11) == 0b10 and facts.num_held(0b01) == 0
    centred = stability_facts(Assembly3D([_post(500), Part3D(PartType.SHORT_PROFILE, 500, 0, 110)]))
    assert centred.num_held(0b11) == 0


def test_facts_of_a_beam_resting_on_two_posts():
    a = Assembly3D([_post(500), _post(600), Part3D(PartType.MEDIUM_PROFILE, 550, 0, 110)])  # x 490-610
    beam = int(np.flatnonzero(a.part_types == int(PartType.MEDIUM_PROFILE))[0])
    posts = [i for i in range(3) if i != beam]
    facts = stability_facts(a)
    assert facts.held_parts((1 << beam) | (1 << posts[0])) == 1 << beam  # on one post: held
    assert facts.num_held(0b111) == 0  # on both: stands
    t = free_table(a, hold_budget=0)
    assert t.first_valid_order() is not None and not t.is_valid(1 << posts[0], beam)


def test_facts_of_a_beam_bolted_between_posts():
    # Posts at x 490-510 and 630-650; the beam between their sides (x 510-630, z 80-100) on two brackets
    # whose foot is under the beam and whose leg is bolted to a post's side.
    a = Assembly3D([_post(500), _post(640), Part3D(PartType.MEDIUM_PROFILE, 570, 0, 90),
                    Part3D(PartType.ANGLE_BRACKET, 520, 0, 70, (2, 0, 0)),
                    Part3D(PartType.ANGLE_BRACKET, 620, 0, 70, (0, 2, 0))])
    assert a.part_types.tolist() == [3, 2, 4, 2, 3]  # post A, bracket A, beam, bracket B, post B
    facts = stability_facts(a)
    assert facts.is_bracket.tolist() == [False, True, False, True, False]
    assert facts.joins.tolist() == [0b00010, 0b00101, 0b01010, 0b10100, 0b01000]
    assert facts.patches[2, 1, 0].tolist() == [510, 530, -10, 10] and np.isnan(facts.patches[1]).all()
    assert facts.clusters(0b00111) == (0b00111,)
    assert facts.held_parts(0b00011) == 0  # a bracket bolted to a post stands with it
    hs = facts.hold_state(0b00111)  # the beam on bracket A only: one body overhanging post A
    assert (hs.held_parts, hs.holder_parts) == (0b00111, 0b00100)  # the holder grips the beam (0.042 kg)
    assert facts.num_held(0b11111) == 0
    t0 = free_table(a, hold_budget=0)
    assert t0.reason(0b10011, 2) == (FailureReason.UNSTABLE, (0, 1, 2))
    assert t0.first_valid_order() == (0, 1, 4, 3, 2)  # bracket B touches only the beam and post B
    assert free_table(a, hold_budget=1).first_valid_order() == (0, 1, 2, 3, 4)
