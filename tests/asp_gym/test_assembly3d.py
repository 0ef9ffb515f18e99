import json

import numpy as np
import pytest

from asp_gym.assembly import Assembly, Part
from asp_gym.assembly3d import Assembly3D, Part3D
from asp_gym.assembly_json import assembly_from_dict, assembly_from_json
from asp_gym.errors import InvalidAssemblyError
from asp_gym.parts import PartType as T
from asp_gym.parts import SurfaceType

STAND = (0, 1, 0)  # local x (the profile's long axis) -> world -z


def post(x, y, z=50.0):
    return Part3D(T.POST, x, y, z, STAND)


def bridge():
    """Two posts 160 mm apart and a long profile resting on both tops."""
    return Assembly3D([post(500, 0), post(500, 160), Part3D(T.LONG_PROFILE, 500, 80, 110, (0, 0, 1))])


def test_a_standing_post_is_a_vertical_box_on_the_table():
    p = post(500, 0)
    assert p.box_mm == (490.0, 510.0, -10.0, 10.0, 0.0, 100.0) and p.extents_mm == (20.0, 20.0, 100.0)
    assert p.mass_kg == pytest.approx(0.035) and np.allclose(p.com_mm, (500, 0, 50))


def test_the_bracket_collides_as_its_l():
    b = Part3D(T.ANGLE_BRACKET, 500, 30, 10)
    foot, leg = b.collision_boxes_mm
    assert foot == (490.0, 510.0, 20.0, 40.0, 0.0, 3.0) and leg == (490.0, 493.0, 20.0, 40.0, 3.0, 20.0)
    assert b.box_mm == (490.0, 510.0, 20.0, 40.0, 0.0, 20.0)
    # its centre of mass sits in the corner of the L, not at the box centre
    assert b.com_mm[0] < 500 and b.com_mm[2] < 10
    # a 3 mm profile-free slot: a short profile can lie on the foot, beside the standing leg (inside the 20 mm box)
    on_foot = Part3D(T.ANGLE_BRACKET, 500, 30, 10, (2, 0, 0))  # upside down: a cube corner, still no overlap test here
    assert on_foot.box_mm == b.box_mm


def test_touching_on_table_and_support_patches():
    a = bridge()
    assert a.level == "frames3d" and a.num_parts == 3
    beam = next(i for i, p in enumerate(a.parts) if p.type == T.LONG_PROFILE)
    assert a.touching[beam].sum() == 2 and a.on_table.tolist().count(True) == 2 and not a.on_table[beam]
    patches = a.contact_patches(beam)
    assert sorted(patches) == sorted(i for i in range(3) if i != beam)
    assert all(r == [(490.0, 510.0, r[0][2], r[0][2] + 20.0)] for r in patches.values())
    posts = [i for i in range(3) if i != beam]
    assert all(a.contact_patches(i) == {-1: [a.parts[i].footprint_mm]} for i in posts)


def test_six_surfaces_per_part_with_their_types():
    a = bridge()
    assert len(a.surfaces) == 18
    first = a.surfaces[:6]
    assert [s.normal for s in first] == ["+z", "+y", "+x", "-y", "-x", "-z"]
    p0 = a.parts[0]
    if p0.type == T.POST:
        assert first[0].type == SurfaceType.POST_END and first[1].type == SurfaceType.POST_LONG
        assert first[0].offset_mm == 100.0 and first[5].offset_mm == 0.0


def test_canonical_numbering_ignores_input_order():
    parts = list(bridge().parts)
    assert Assembly3D(parts[::-1]) == bridge() and hash(Assembly3D(parts[::-1])) == hash(bridge())


def test_from_flat_keeps_the_flat_contacts():
    flat = Assembly((Part(T.LONG_PROFILE, 500, 0), Part(T.SHORT_PROFILE, 500, 20), Part(T.ANGLE_BRACKET, 500, 40),
                     Part(T.SHORT_PROFILE, 600, 20, 90)))
    a = Assembly3D.from_flat(flat)
    assert a.num_parts == flat.num_parts and (a.touching == flat.touching).all() and a.on_table.all()
    assert [p.rot[:2] for p in a.parts] == [(0, 0)] * 4


@pytest.mark.parametrize("parts, match", [
    ([post(500, 0), post(505, 0)], "part 1: field 'x_mm'/'y_mm'/'z_mm': overlaps part 0"),
    ([post(500, 0), Part3D(T.SHORT_PROFILE, 500, 200, 110)], "part 1: .*touches neither the table nor another part"),
    ([post(500, 0, z=40)], "part 0: field 'z_mm': bottom at -10 mm is below the table top"),
    ([post(50, 0)], "part 0: field 'x_mm'/'y_mm': footprint comes within the keep-out"),
    ([post(500, 0, z=360)], "part 0: field 'z_mm': top at 410 mm is above the 400 mm limit"),
])
def test_invalid_layouts_name_the_part_and_field(parts, match):
    with pytest.raises(InvalidAssemblyError, match=match):
        Assembly3D(parts)


@pytest.mark.parametrize("kwargs, match", [
    (dict(type=7), "field 'type': unknown part type 7"),
    (dict(rot=(0, 4, 0)), "field 'rot'"),
    (dict(rot=(0, 1)), "field 'rot'"),
    (dict(z_mm=float("nan")), "field 'z_mm': nan is not finite"),
])
def test_invalid_part_fields(kwargs, match):
    args = dict(type=T.POST, x_mm=500, y_mm=0, z_mm=50, rot=STAND) | kwargs
    with pytest.raises(InvalidAssemblyError, match=match):
        Part3D(**args)


def test_schema_version_2_round_trips_and_version_1_stays_flat():
    a = bridge()
    doc = a.to_dict()
    assert doc["version"] == 2 and doc["level"] == "frames3d" and doc["parts"][0]["rot"] == list(a.parts[0].rot)
    assert assembly_from_json(a.to_json()) == a == Assembly3D.from_dict(json.loads(a.to_json(indent=1)))
    flat = Assembly((Part(T.LONG_PROFILE, 500, 0),))
    assert flat.to_dict()["version"] == 1 and "level" not in flat.to_dict()
    assert type(assembly_from_dict(flat.to_dict())) is Assembly
    with pytest.raises(InvalidAssemblyError, match="a flat assembly .*Assembly3D.from_flat"):
        Assembly3D.from_dict(flat.to_dict())


@pytest.mark.parametrize("change, match", [
    (lambda d: d.update(level="flat"), "field 'level': 'flat' is not a level of schema version 2"),
    (lambda d: d["parts"][0].update(yaw_deg=90), r"part 0: unknown field\(s\) \['yaw_deg'\]"),
    (lambda d: d["parts"][0].pop("z_mm"), "part 0: field 'z_mm': missing"),
    (lambda d: d["parts"][0].update(type="plate"), "part 0: field 'type': unknown part type 'plate'"),
    (lambda d: d["parts"][1].update(rot=[0, 0.5, 0]), "part 1: field 'rot'"),
])
def test_version_2_errors_name_the_field(change, match):
    doc = bridge().to_dict()
    change(doc)
    with pytest.raises(InvalidAssemblyError, match=match):
        assembly_from_dict(doc)


def test_version_1_refuses_a_level_field():
    doc = Assembly((Part(T.LONG_PROFILE, 500, 0),)).to_dict() | {"level": "flat"}
    with pytest.raises(InvalidAssemblyError, match=r"unknown field\(s\) \['level'\]"):
        assembly_from_dict(doc)
