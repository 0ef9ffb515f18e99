import json

import numpy as np
import pytest
from helpers import B, L, S, t_joint_with_bracket
from hypothesis import given, settings
from hypothesis import strategies as st

from asp_gym import MAX_ASSEMBLY_PARTS, Assembly, AssemblyGenerator, InvalidAssemblyError, Part, PartType
from asp_gym.parts import PART_DIMS, SURFACES_PER_PART


def test_catalog_matches_thesis_surface_counts():
    assert SURFACES_PER_PART == {S: 4, L: 4, B: 2}
    assert PART_DIMS[S].width_mm == PART_DIMS[L].width_mm == 20.0
    assert PART_DIMS[S].length_mm < PART_DIMS[L].length_mm


def test_parts_are_numbered_from_the_origin():
    # an end-to-end run along x: short [490, 550], short [550, 610], long [610, 790]
    a = Assembly((Part(L, 700, 0, 0), Part(S, 520, 0, 0), Part(S, 580, 0, 0)))
    assert [p.x_mm for p in a.parts] == [520, 580, 700]


def test_canonical_order_is_independent_of_input_order():
    a = t_joint_with_bracket()
    b = Assembly(tuple(reversed(a.parts)))
    assert a == b and hash(a) == hash(b)


def test_surfaces_clockwise_from_top():
    a = Assembly((Part(L, 500, 0, 0),))
    normals = [s.normal for s in a.surfaces]
    assert normals == ["+y", "+x", "-y", "-x"]
    assert [int(s.type) for s in a.surfaces] == [3, 2, 3, 2]
    rotated = Assembly((Part(L, 500, 0, 90),))
    assert [int(s.type) for s in rotated.surfaces] == [2, 3, 2, 3]
    bracket = Assembly((Part(B, 500, 0, 90),))
    assert [s.normal for s in bracket.surfaces] == ["+x", "-x"]


def test_json_round_trip():
    a = t_joint_with_bracket()
    text = a.to_json()
    assert json.loads(text)["version"] == 1
    assert Assembly.from_json(text) == a


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 15))
def test_generated_assemblies_round_trip(seed, n):
    a = AssemblyGenerator(min_parts=n, max_parts=n).sample(np.random.default_rng(seed))
    assert a.num_parts == n
    assert Assembly.from_json(a.to_json()) == a


def _bad(parts):
    return json.dumps({"schema": "asp_gym.assembly", "version": 1, "parts": parts})


GOOD = {"type": "long_profile", "x_mm": 500, "y_mm": 0, "yaw_deg": 0}


@pytest.mark.parametrize(
    "text, fragments",
    [
        (_bad([GOOD, dict(GOOD, type="hex_nut", y_mm=20)]), ["part 1", "'type'", "hex_nut"]),
        (_bad([GOOD, dict(GOOD, y_mm=10)]), ["part 1", "overlaps part 0"]),
        (_bad([GOOD, dict(GOOD, y_mm=20, yaw_deg=45)]), ["part 1", "'yaw_deg'", "multiple of 90"]),
        (_bad([]), ["'parts'", "at least one"]),
        (_bad([dict(GOOD, x_mm=500 + 200 * i) for i in range(MAX_ASSEMBLY_PARTS + 1)]), ["more than the maximum"]),
        ("{not json", ["malformed JSON"]),
        (_bad([GOOD, dict(GOOD, y_mm=300)]), ["part 1", "touches no other part"]),
        (_bad([dict(GOOD, x_mm=1500)]), ["part 0", "'x_mm'", "leaves the table"]),
        (_bad([dict(GOOD, x_mm=50)]), ["part 0", "robot base"]),
        (_bad([dict(GOOD, x_mm="far")]), ["part 0", "'x_mm'", "not a number"]),
        (_bad([{"type": "long_profile", "y_mm": 0}]), ["part 0", "'x_mm'", "missing"]),
        (json.dumps({"version": 7, "parts": [GOOD]}), ["'version'", "7"]),
        (json.dumps([1, 2]), ["JSON object"]),
    ],
)
def test_bad_input_names_part_and_field(text, fragments):
    with pytest.raises(InvalidAssemblyError) as exc:
        Assembly.from_json(text)
    assert isinstance(exc.value, ValueError)
    for f in fragments:
        assert f in str(exc.value), (f, str(exc.value))


def test_bad_part_values_raise_in_constructor():
    with pytest.raises(InvalidAssemblyError, match="yaw_deg"):
        Part(PartType.SHORT_PROFILE, 0, 0, 30)
    with pytest.raises(InvalidAssemblyError, match="type"):
        Part(9, 0, 0, 0)
    with pytest.raises(InvalidAssemblyError, match="not finite"):
        Part(PartType.SHORT_PROFILE, float("nan"), 0, 0)
    with pytest.raises(InvalidAssemblyError, match="at least one"):
        Assembly(())


def test_disconnected_groups_are_rejected():
    # two touching pairs far apart: every part touches another, but the assembly is not connected
    parts = (Part(L, 500, 0, 0), Part(L, 500, 20, 0), Part(L, 500, 300, 0), Part(L, 500, 320, 0))
    with pytest.raises(InvalidAssemblyError, match="not connected"):
        Assembly(parts)
