import math

import numpy as np
import pytest

from asp_gym.assembly3d import Assembly3D
from asp_gym.generator3d import FRAME_KINDS, FrameGenerator, kind_summary
from asp_gym.generator3d_layouts import KIND_MIN_PARTS, boxes_overlap, build_layout
from asp_gym.parts import PartType


@pytest.fixture(scope="module")
def thousand():
    g = FrameGenerator()
    rng = np.random.default_rng(2026)
    return [g.sample_with_kind(rng) for _ in range(1000)]


def _area(a, b):
    """Area of the face patch two boxes share (0 when they overlap in volume or only meet on an edge)."""
    ov = [min(a[2 * k + 1], b[2 * k + 1]) - max(a[2 * k], b[2 * k]) for k in range(3)]
    flat = [k for k in range(3) if abs(ov[k]) < 1e-6]
    if min(ov) < -1e-6 or len(flat) != 1:
        return 0.0
    return float(np.prod([ov[k] for k in range(3) if k != flat[0]]))


def test_same_seed_same_frames():
    g = FrameGenerator()
    a = [[g.sample_with_kind(np.random.default_rng(7)) for _ in range(3)] for _ in range(2)]
    assert a[0] == a[1]
    b = {g.sample(np.random.default_rng(s)) for s in range(30)}
    assert len(b) >= 28


def test_thousand_samples_are_valid_frames_of_the_right_sizes(thousand):
    sizes = [a.num_parts for a, _ in thousand]
    assert set(sizes) == set(range(3, 16))
    for a, _ in thousand:
        assert isinstance(a, Assembly3D) and a.level == "frames3d"
        assert Assembly3D(a.parts) == a  # the constructor validates again (overlap, table, keep-out, connected)
        assert Assembly3D.from_json(a.to_json()) == a
    types = {PartType(int(t)) for a, _ in thousand for t in a.part_types}
    assert types == set(PartType)


def test_frames_checked_without_the_constructor(thousand):
    """No two collision boxes share volume, everything is between the table and 400 mm, and every part is
    connected to the table through face contacts (checked here, not by Assembly3D)."""
    for a, _ in thousand[:200]:
        boxes = [p.collision_boxes_mm for p in a.parts]
        n = a.num_parts
        for i in range(n):
            for j in range(i):
                for b in boxes[i]:
                    for c in boxes[j]:
                        assert min(min(b[2 * k + 1], c[2 * k + 1]) - max(b[2 * k], c[2 * k]) for k in range(3)) <= 1e-6
        assert all(0.0 <= p.box_mm[4] and p.box_mm[5] <= 400.0 for p in a.parts)
        reached = {i for i in range(n) if any(b[4] == 0.0 for b in boxes[i])}
        grow = True
        while grow:
            new = {j for j in range(n) for i in reached if j not in reached
                   and any(_area(b, c) > 0 for b in boxes[i] for c in boxes[j])}
            reached |= new
            grow = bool(new)
        assert reached == set(range(n))


def test_every_kind_present_and_summarised(thousand):
    kinds = [k for _, k in thousand]
    assert set(kinds) == set(FRAME_KINDS)
    assert all(kinds.count(k) >= 100 for k in FRAME_KINDS)  # default weights are uniform
    text = kind_summary(thousand)
    lines = text.splitlines()
    assert lines[0].split()[:3] == ["kind", "count", "share"]
    assert [ln.split()[0] for ln in lines[1:-1]] == list(FRAME_KINDS)
    assert sum(int(ln.split()[1]) for ln in lines[1:-1]) == 1000
    assert lines[-1].split() == ["total", "1000"]


def test_every_part_centre_in_the_reach_band(thousand):
    r = [math.hypot(p.x_mm, p.y_mm) for a, _ in thousand for p in a.parts]
    assert 400.0 <= min(r) and max(r) <= 800.0
    assert min(r) < 450.0 and max(r) > 750.0  # the band is used, not a narrow ring inside it
    posts = [math.hypot(p.x_mm, p.y_mm) for a, _ in thousand for p in a.parts if p.type == PartType.POST]
    assert 400.0 <= min(posts) and 700.0 < max(posts) <= 750.0
    assert all(p.x_mm % 10 == 0 and p.y_mm % 10 == 0 and p.z_mm % 10 == 0 for a, _ in thousand for p in a.parts)
    narrow = FrameGenerator(reach_mm=(550.0, 650.0), max_parts=6)
    rng = np.random.default_rng(3)
    for _ in range(50):
        a = narrow.sample(rng)
        assert all(550.0 <= math.hypot(p.x_mm, p.y_mm) <= 650.0 for p in a.parts)


def test_kind_weights_control_the_mix():
    g = FrameGenerator(kind_weights=(0, 0, 1, 0, 0))
    rng = np.random.default_rng(4)
    assert {g.sample_with_kind(rng)[1] for _ in range(40)} == {"cantilever"}
    g = FrameGenerator(min_parts=3, max_parts=6, kind_weights=(0, 1, 0, 0, 0))  # side beams need 5 parts
    drawn = [g.sample_with_kind(rng) for _ in range(30)]
    assert {k for _, k in drawn} == {"side_beam"} and {a.num_parts for a, _ in drawn} == {5, 6}


def test_filler_weights_control_the_fillers():
    rng = np.random.default_rng(13)
    crossed_only = FrameGenerator(min_parts=8, max_parts=12, kind_weights=(1, 0, 0, 0, 0), filler_weights=(1, 0, 0))
    crossed = 0
    for _ in range(20):  # a portal's bays have no bracket, and crossed profiles add none
        a = crossed_only.sample(rng)
        assert PartType.ANGLE_BRACKET not in {p.type for p in a.parts}
        assert all(p.z_mm >= 110.0 for p in a.parts if p.type != PartType.POST)  # on the beams, layer over layer
        crossed += sum(p.z_mm >= 130.0 for p in a.parts)
    assert crossed >= 20
    under_beams = FrameGenerator(min_parts=8, max_parts=12, kind_weights=(1, 0, 0, 0, 0), filler_weights=(0, 0, 1))
    brackets = [p for _ in range(20) for p in under_beams.sample(rng).parts if p.type == PartType.ANGLE_BRACKET]
    assert len(brackets) >= 20  # every filler bracket has its foot up against a beam on the post tops
    assert all(p.collision_boxes_mm[0][5] == 100.0 == p.box_mm[5] for p in brackets)


def test_side_beam_brackets_sit_in_the_corner_of_post_side_and_beam_bottom():
    g = FrameGenerator(kind_weights=(0, 1, 0, 0, 0), min_parts=5, max_parts=5)
    rng = np.random.default_rng(5)
    for _ in range(20):
        a, _ = g.sample_with_kind(rng)
        types = [PartType(int(t)) for t in a.part_types]
        assert types.count(PartType.POST) == 2 and types.count(PartType.ANGLE_BRACKET) == 2
        beam = next(p for p in a.parts if p.type not in (PartType.POST, PartType.ANGLE_BRACKET))
        for br in (p for p in a.parts if p.type == PartType.ANGLE_BRACKET):
            foot, leg = br.collision_boxes_mm
            assert _area(foot, beam.box_mm) == 400.0  # the foot (turned up) presses the beam's bottom
            assert max(_area(leg, p.box_mm) for p in a.parts if p.type == PartType.POST) >= 20.0 * 17.0
            assert br.box_mm[4] > 0.0  # in the air: the brackets are the beam's only support
        assert not a.on_table[np.array([p.type != PartType.POST for p in a.parts])].any()


def test_corner_brackets_lean_their_leg_on_a_part():
    g = FrameGenerator(kind_weights=(1, 0, 0, 0, 1))
    rng = np.random.default_rng(6)
    seen = 0
    for _ in range(100):
        a = g.sample(rng)
        for br in (p for p in a.parts if p.type == PartType.ANGLE_BRACKET):
            foot, leg = br.collision_boxes_mm
            walls = [p for p in a.parts if p is not br and p.type != PartType.ANGLE_BRACKET]
            assert max(_area(leg, p.box_mm) for p in walls) >= 20.0 * 17.0
            seen += 1
    assert seen > 100


def test_layouts_never_overlap_and_have_exactly_the_asked_size():
    rng = np.random.default_rng(8)
    for kind in FRAME_KINDS:
        for n in range(KIND_MIN_PARTS[kind], 16):
            boxes = build_layout(kind, n, rng)
            assert boxes is not None and len(boxes) == n
            assert not any(boxes_overlap(boxes[i], boxes[j]) for i in range(n) for j in range(i))


def test_bad_arguments():
    with pytest.raises(ValueError, match="min_parts"):
        FrameGenerator(min_parts=5, max_parts=3)
    with pytest.raises(ValueError, match="max_parts"):
        FrameGenerator(max_parts=25)
    with pytest.raises(ValueError, match="kind_weights"):
        FrameGenerator(kind_weights=(1, 1))
    with pytest.raises(ValueError, match="filler_weights"):
        FrameGenerator(filler_weights=(0, 0, 0))
    with pytest.raises(ValueError, match="no weighted kind fits"):
        FrameGenerator(min_parts=3, max_parts=4, kind_weights=(0, 0, 0, 1, 0))
    with pytest.raises(ValueError, match="reach_mm"):
        FrameGenerator(reach_mm=(800.0, 400.0))
    with pytest.raises(ValueError, match="post_reach_mm"):
        FrameGenerator(post_reach_mm=300.0)
    with pytest.raises(ValueError, match="kind="):
        FrameGenerator().generate(3, np.random.default_rng(0), kind="span")
    assert FrameGenerator().generate_with_kind(5, np.random.default_rng(0), kind="span")[1] == "span"
    only_beam_brackets = FrameGenerator(min_parts=7, max_parts=7, kind_weights=(0, 1, 0, 0, 0), filler_weights=(0, 0, 1))
    with pytest.raises(RuntimeError, match="filler_weights"):  # side beams leave no post top to hang one under
        only_beam_brackets.sample(np.random.default_rng(0))
    with pytest.raises(RuntimeError, match="widen"):
        FrameGenerator(reach_mm=(600.0, 601.0), attempts=2).generate(15, np.random.default_rng(0), kind="portal")


def _frames(kind, n, seed, count):
    g = FrameGenerator(min_parts=n, max_parts=n)
    rng = np.random.default_rng(seed)
    return [g.generate(n, rng, kind=kind) for _ in range(count)]


def test_known_answers_of_the_constructions_under_the_stability_rule():
    stability = pytest.importorskip("asp_gym.stability")  # the lead merges it from helper 1
    for a in _frames("portal", 3, 9, 10):  # a beam on two post tops stands; alone on one post it is held
        f = stability.stability_facts(a)
        beam = next(i for i, p in enumerate(a.parts) if p.type != PartType.POST)
        post = next(i for i, p in enumerate(a.parts) if p.type == PartType.POST)
        assert f.num_held(0b111) == 0 and f.num_held((1 << beam) | (1 << post)) == 1
    for a in _frames("side_beam", 5, 10, 10):  # brackets first: nothing is ever held
        f = stability.stability_facts(a)
        brackets = sum(1 << i for i, p in enumerate(a.parts) if p.type in (PartType.POST, PartType.ANGLE_BRACKET))
        assert f.num_held(brackets) == 0 and f.num_held(0b11111) == 0
    held_midway = 0
    for a in _frames("span", 5, 11, 30):  # each cantilever is held until the tie joins the pair (or never stands)
        f = stability.stability_facts(a)
        posts = sum(1 << i for i, p in enumerate(a.parts) if p.type == PartType.POST)
        beams = [i for i, p in enumerate(a.parts) if p.type in (PartType.MEDIUM_PROFILE, PartType.LONG_PROFILE)]
        assert len(beams) == 2 and all(f.num_held(posts | (1 << b)) == 1 for b in beams)
        tie = next(p.type for i, p in enumerate(a.parts) if not posts >> i & 1 and i not in beams)
        assert (f.num_held(0b11111) == 0) == (tie == PartType.ANGLE_BRACKET)
        held_midway += tie == PartType.ANGLE_BRACKET
    assert held_midway >= 15


def test_natural_mix_has_frames_that_stand_and_frames_that_fall():
    stability = pytest.importorskip("asp_gym.stability")
    g = FrameGenerator()
    rng = np.random.default_rng(12)
    falls = {k: [] for k in FRAME_KINDS}
    for _ in range(400):
        a, kind = g.sample_with_kind(rng)
        falls[kind].append(stability.stability_facts(a).num_held((1 << a.num_parts) - 1) > 0)
    share = {k: float(np.mean(v)) for k, v in falls.items()}
    assert share["portal"] < 0.2 and share["side_beam"] < 0.2  # they stand, unless a crossed profile overhangs
    assert all(0.2 < share[k] < 0.8 for k in ("cantilever", "span", "stack"))
    overall = np.mean([x for v in falls.values() for x in v])
    assert 0.2 < overall < 0.45
