"""The MuJoCo settle test on tiny hand-built frames with known answers.

Most parts are Part3D-like boxes built here (world axis-aligned collision boxes, mass, centre of mass), so
the physics is tested apart from the data model; the last test takes real ``Assembly3D`` frames and checks
the settle test against the analytic rule on every placed set: a profile on the table stays; a beam on one post falls
when its centre of mass is beyond the post's top and stays when it is over it; a beam between two posts
falls alone and stays when brackets under it bolt it to the posts; a held part stays put.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from asp_gym.assembly3d import Assembly3D, Part3D
from asp_gym.parts import PartType
from asp_gym.sim.settle import SettleConfig, SettleResult, build_settle_model, settle_test
from asp_gym.stability import stability_facts

Box = tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class _Part:
    """The fields of ``Part3D`` that the settle test reads, for boxes given in world millimetres."""

    type: PartType
    collision_boxes_mm: tuple[Box, ...]
    mass_kg: float

    def _boxes(self) -> np.ndarray:
        return np.array(self.collision_boxes_mm, dtype=float)

    @property
    def x_mm(self) -> float:
        b = self._boxes()
        return (b[:, 0].min() + b[:, 1].max()) / 2

    @property
    def y_mm(self) -> float:
        b = self._boxes()
        return (b[:, 2].min() + b[:, 3].max()) / 2

    @property
    def z_mm(self) -> float:
        b = self._boxes()
        return (b[:, 4].min() + b[:, 5].max()) / 2

    @property
    def com_mm(self) -> np.ndarray:
        b = self._boxes()
        vol = np.prod(b[:, 1::2] - b[:, 0::2], axis=1)
        return ((b[:, 1::2] + b[:, 0::2]) / 2 * vol[:, None]).sum(axis=0) / vol.sum()


def _share_face(a: Box, b: Box) -> bool:
    for ax in range(3):
        if a[2 * ax + 1] == b[2 * ax] or b[2 * ax + 1] == a[2 * ax]:
            if all(min(a[2 * k + 1], b[2 * k + 1]) > max(a[2 * k], b[2 * k]) for k in range(3) if k != ax):
                return True
    return False


@dataclass(frozen=True)
class _Assembly:
    parts: tuple[_Part, ...]

    @property
    def touching(self) -> np.ndarray:
        n = len(self.parts)
        return np.array([[i != j and any(_share_face(a, b) for a in self.parts[i].collision_boxes_mm
                                         for b in self.parts[j].collision_boxes_mm) for j in range(n)]
                         for i in range(n)])


def _box(cx: float, cy: float, cz: float, ex: float, ey: float, ez: float) -> Box:
    return (cx - ex / 2, cx + ex / 2, cy - ey / 2, cy + ey / 2, cz - ez / 2, cz + ez / 2)


def _profile(cx: float, cz: float, length: float = 180.0) -> _Part:
    return _Part(PartType.LONG_PROFILE, (_box(cx, 0.0, cz, length, 20.0, 20.0),), 0.35 * length / 1000)


def _post(cx: float) -> _Part:
    return _Part(PartType.LONG_PROFILE, (_box(cx, 0.0, 50.0, 20.0, 20.0, 100.0),), 0.035)


def _bracket(face_x: float, side: int, top_z: float) -> _Part:
    """An L under a beam at ``top_z``, its standing leg against a post face at ``face_x`` (side +1: post on -x)."""
    x0, x1 = (face_x, face_x + 20.0) if side > 0 else (face_x - 20.0, face_x)
    leg = (x0, x0 + 3.0) if side > 0 else (x1 - 3.0, x1)
    return _Part(PartType.ANGLE_BRACKET, ((x0, x1, -10.0, 10.0, top_z - 3.0, top_z),
                                          (leg[0], leg[1], -10.0, 10.0, top_z - 20.0, top_z - 3.0)), 0.02)


# Two posts at x = 420 and 580 (inner faces 430 / 570), a 140 mm beam between them at z 80..100, and a
# bracket under each end of the beam against a post: parts 0, 1 posts, 2 beam, 3 left bracket, 4 right.
FRAME = _Assembly((_post(420.0), _post(580.0), _Part(PartType.LONG_PROFILE, (_box(500.0, 0.0, 90.0, 140.0, 20.0, 20.0),),
                                                      0.049), _bracket(430.0, +1, 80.0), _bracket(570.0, -1, 80.0)))


def _still(result: SettleResult, tol_mm: float = 0.1) -> None:
    placed = [i for i in range(len(result.displacement_mm)) if result.placed >> i & 1]
    assert result.moved == 0
    assert np.all(result.displacement_mm[placed] < tol_mm), result.displacement_mm
    assert np.all(result.rotation_deg[placed] < 0.1), result.rotation_deg
    assert np.all(result.speed_mm_s[placed] < 1.0), result.speed_mm_s


def test_a_profile_on_the_table_stays_still() -> None:
    result = settle_test(_Assembly((_profile(500.0, 10.0),)), placed=1)
    _still(result)
    assert result.displacement_mm[0] < 0.01  # flush on the table: sinks by the soft-contact depth only


def test_side_by_side_flush_profiles_do_not_jitter_over_many_steps() -> None:
    asm = _Assembly((_profile(500.0, 10.0), _Part(PartType.LONG_PROFILE, (_box(500.0, 20.0, 10.0, 180.0, 20.0, 20.0),),
                                                     0.063), _profile(500.0, 30.0)))
    _still(settle_test(asm, placed=[0, 1, 2], steps=2000))


@pytest.mark.parametrize(("offset_mm", "falls"), [(-0.5, False), (-5.0, False), (0.5, True), (70.0, True)])
def test_a_beam_on_one_post_falls_exactly_when_its_centre_of_mass_is_beyond_the_post(offset_mm: float,
                                                                                    falls: bool) -> None:
    # the post's top spans x 490..510; the beam's centre of mass is offset_mm beyond its +x edge
    asm = _Assembly((_post(500.0), _profile(510.0 + offset_mm, 110.0)))
    result = settle_test(asm, placed=0b11)
    assert bool(result.moved >> 1 & 1) is falls
    if not falls:
        _still(result)


def test_a_held_beam_stays_and_a_placed_set_without_the_beam_ignores_it() -> None:
    asm = _Assembly((_post(500.0), _profile(580.0, 110.0)))
    result = settle_test(asm, placed=[0, 1], held=[1])
    _still(result)
    assert result.displacement_mm[1] == 0.0
    alone = settle_test(asm, placed=0b01)
    _still(alone)
    assert np.isnan(alone.displacement_mm[1]) and alone.moved_parts == ()


def test_a_beam_between_two_posts_falls_alone_and_stays_when_brackets_bolt_it() -> None:
    loose = settle_test(FRAME, placed=0b00111)
    assert loose.moved_parts == (2,)
    assert loose.displacement_mm[2] > 50.0  # down to the table
    _still(settle_test(FRAME, placed=0b11111), tol_mm=0.05)
    _still(settle_test(FRAME, placed=0b11111, steps=3000), tol_mm=0.05)


def test_one_bracket_does_not_hold_a_cantilever_unless_its_cluster_is_held() -> None:
    cantilever = 0b01101  # left post, beam, left bracket: the cluster's centre of mass is beyond the post
    assert settle_test(FRAME, placed=cantilever).moved == cantilever
    _still(settle_test(FRAME, placed=cantilever, held=cantilever))


def test_welds_join_brackets_to_what_they_touch_and_held_pairs_are_not_welded() -> None:
    assert build_settle_model(FRAME, 0b11111, 0).neq == 4
    assert build_settle_model(FRAME, 0b11111, 0b01001).neq == 3  # post 0 and bracket 3 both fixed
    assert build_settle_model(FRAME, 0b00111, 0).neq == 0
    model = build_settle_model(FRAME, 0b11111, 0b00001)
    assert model.body("part0").dofnum == 0 and model.body("part2").dofnum == 6


def test_the_model_carries_each_parts_mass_and_centre_of_mass() -> None:
    model = build_settle_model(FRAME, 0b11111, 0)
    bracket = FRAME.parts[3]
    body = model.body("part3")
    assert body.mass[0] == pytest.approx(0.02)
    centre = np.array([bracket.x_mm, bracket.y_mm, bracket.z_mm])
    np.testing.assert_allclose(body.ipos * 1000, bracket.com_mm - centre, atol=1e-9)


def test_wrong_arguments_give_one_line_errors() -> None:
    with pytest.raises(ValueError, match="not placed"):
        settle_test(FRAME, placed=0b1, held=0b10)
    with pytest.raises(ValueError, match="outside 0..4"):
        settle_test(FRAME, placed=0b100000)
    with pytest.raises(ValueError, match="index"):
        settle_test(FRAME, placed=[7])
    with pytest.raises(ValueError, match="SettleConfig.weld_timeconst_s"):
        SettleConfig(weld_timeconst_s=0.001)


@pytest.mark.parametrize(("shift_mm", "falls"), [(0.0, False), (-10.0, True)])
def test_welds_are_stiff_enough_for_a_cantilever_carried_by_light_brackets(shift_mm: float, falls: bool) -> None:
    # A post with a bracket at its foot (on the table) and one at its top, under a 180 mm profile that
    # overhangs towards -x: the cluster's centre of mass lies 2.6 mm inside its support (x 650..690);
    # shifting the profile 10 mm puts it 2.0 mm outside. With soft welds (solimp 0.99) the first case
    # tipped over: nearly all the weight goes through a 20 g bracket.
    foot = _Part(PartType.ANGLE_BRACKET, ((650.0, 670.0, -10.0, 10.0, 0.0, 3.0), (667.0, 670.0, -10.0, 10.0, 3.0, 20.0)), 0.02)
    top = _Part(PartType.ANGLE_BRACKET, ((690.0, 710.0, -10.0, 10.0, 97.0, 100.0), (690.0, 693.0, -10.0, 10.0, 80.0, 97.0)),
                0.02)
    post = _Part(PartType.LONG_PROFILE, ((670.0, 690.0, -10.0, 10.0, 0.0, 100.0),), 0.035)
    beam = _Part(PartType.LONG_PROFILE, (_box(620.0 + shift_mm, 0.0, 110.0, 180.0, 20.0, 20.0),), 0.063)
    asm = _Assembly((post, foot, top, beam))
    assert asm.touching[2, 3] and asm.touching[0, 1] and asm.touching[0, 2]  # both brackets bolt the post
    result = settle_test(asm, placed=0b1111)
    if falls:
        assert result.moved == 0b1111
    else:
        _still(result)


# ------------------------------------------------------------------- real Assembly3D: agreement with the rule
def _real_post(x: float) -> Part3D:
    return Part3D(PartType.POST, x, 0.0, 50.0, (0, 1, 0))  # standing: 20 x 20 x 100, on the table


REAL = {
    "profile off-centre on a post": Assembly3D([_real_post(500), Part3D(PartType.SHORT_PROFILE, 520, 0, 110)]),
    "beam on two posts": Assembly3D([_real_post(500), _real_post(600), Part3D(PartType.MEDIUM_PROFILE, 550, 0, 110)]),
    "beam bolted between posts": Assembly3D([
        _real_post(500), _real_post(640), Part3D(PartType.MEDIUM_PROFILE, 570, 0, 90),
        Part3D(PartType.ANGLE_BRACKET, 520, 0, 70, (2, 0, 0)), Part3D(PartType.ANGLE_BRACKET, 620, 0, 70, (0, 2, 0))]),
}


@pytest.mark.parametrize("name", sorted(REAL))
def test_the_settle_test_agrees_with_the_rule_on_every_placed_set(name: str) -> None:
    asm = REAL[name]
    facts = stability_facts(asm)
    for state in range(1, 1 << asm.num_parts):
        hold = facts.hold_state(state)
        result = settle_test(asm, state, hold.held_parts)
        assert result.moved == 0, (name, bin(state))  # the stable parts stand, the held ones are fixed
        for cluster in hold.held_clusters:
            released = settle_test(asm, state, hold.held_parts & ~cluster)
            assert released.moved & cluster, (name, bin(state), bin(cluster))


# ---------------------------------------------------------------------------- loads, against the settle test
_POST = Part3D(PartType.POST, 500, 0, 50, (0, 1, 0))  # x 490-510, z 0-100


def test_a_part_on_the_overhang_of_a_stable_beam_makes_it_held():
    beam = Part3D(PartType.MEDIUM_PROFILE, 500, 0, 110)  # x 440-560, centred on the post
    top = Part3D(PartType.SHORT_PROFILE, 550, 0, 130, (0, 0, 1))  # crosswise on the beam's +x end
    asm = Assembly3D([_POST, beam, top])
    b, full = asm.parts.index(beam), 0b111
    assert stability_facts(asm, pass_loads=False).held_parts(full) == 0  # each cluster's own weight is supported
    assert stability_facts(asm).held_parts(full) == 1 << b  # beam + load: (0.042 * 500 + 0.021 * 550) / 0.063 = 516.7
    assert settle_test(asm, full).moved >> b & 1  # and it falls


def test_a_part_on_the_other_end_of_a_held_beam_is_a_counterweight():
    beam = Part3D(PartType.MEDIUM_PROFILE, 540, 0, 110)  # x 480-600: its centre of mass beyond the post
    weight = Part3D(PartType.LONG_PROFILE, 485, 0, 130, (0, 0, 1))  # crosswise over the beam's -x end
    asm = Assembly3D([_POST, beam, weight])
    b, full = asm.parts.index(beam), 0b111
    assert stability_facts(asm, pass_loads=False).held_parts(full) == 1 << b
    assert stability_facts(asm).held_parts(full) == 0  # (0.042 * 540 + 0.063 * 485) / 0.105 = 507 inside 490-510
    assert settle_test(asm, full).moved == 0  # released, the beam stands
    assert settle_test(asm, full ^ (1 << asm.parts.index(weight))).moved >> b & 1  # without the weight it falls
