"""The assembly model (asp_gym/assembly.py): canonical numbering, surfaces, layout checks, keep-out; its JSON
schema: test_assembly_json.py."""

import numpy as np
import pytest
from helpers import B, L, S, t_joint_with_bracket

from asp_gym import Assembly, AssemblyGenerator, InvalidAssemblyError, Part, PartType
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


def _doc(parts) -> dict:
    return {"schema": "asp_gym.assembly", "version": 1, "parts": parts}


def test_layout_errors_name_parts_in_the_users_order():
    # issue 10: part 0 of the file overlapped part 3, but the message named canonical parts 4 and 1
    parts = [
        {"type": "long_profile", "x_mm": 700, "y_mm": 0},    # canonical 3 (after the three below)
        {"type": "long_profile", "x_mm": 520, "y_mm": 20},
        {"type": "long_profile", "x_mm": 520, "y_mm": -20},
        {"type": "short_profile", "x_mm": 700, "y_mm": 10},  # overlaps the first part
    ]
    with pytest.raises(InvalidAssemblyError, match=r"^part 3: field 'x_mm'/'y_mm': overlaps part 0$"):
        Assembly.from_dict(_doc(parts))
    dup = [parts[1], parts[2], dict(parts[1])]
    with pytest.raises(InvalidAssemblyError, match=r"^part 2: .*overlaps part 0$"):
        Assembly.from_dict(_doc(dup))
    # the constructor names positions in the sequence it was given, too
    with pytest.raises(InvalidAssemblyError, match=r"^part 1: field 'x_mm'/'y_mm': touches no other part$"):
        Assembly((Part(L, 560, 0, 0), Part(L, 560, 300, 0), Part(L, 560, 20, 0)))


def test_keepout_covers_every_registered_robot_base():
    # issue 10: parts inside the base of iiwa7_offset (at (-150, 300) mm) were accepted
    from asp_gym.assembly import ROBOT_BASES_MM, ROBOT_KEEPOUT_RADIUS_MM
    from asp_gym.sim.robot import ROBOTS

    assert {n: (round(1000 * r.base_pos_m[0], 6), round(1000 * r.base_pos_m[1], 6)) for n, r in ROBOTS.items()} \
        == ROBOT_BASES_MM
    with pytest.raises(InvalidAssemblyError, match=r"part 0: .*robot base at \(-150, 300\) mm \(iiwa7_offset\)"):
        Assembly((Part(S, -150, 300, 0),))
    edge = -150 + ROBOT_KEEPOUT_RADIUS_MM + 30  # the footprint's near end exactly at the keep-out radius
    Assembly((Part(S, edge, 300, 0),))
    with pytest.raises(InvalidAssemblyError, match="robot base at"):
        Assembly((Part(S, edge - 1, 300, 0),))


def test_generator_keeps_clear_of_every_base_and_of_its_robots_own():
    from asp_gym.assembly import keepout_violation
    from asp_gym.sim.robot import get_robot

    moved = get_robot("iiwa7").with_base((0.3, 0.3, 0.0))  # a base at the inner edge of the generator's ring

    def inside_the_moved_base(robot) -> int:
        g, rng = AssemblyGenerator(min_parts=5, max_parts=7, robot=robot), np.random.default_rng(0)
        return sum(any(keepout_violation(p.footprint_mm, [(300.0, 300.0)]) for p in g.sample(rng).parts)
                   for _ in range(40))

    assert inside_the_moved_base(None) > 5  # the registered bases alone do not keep this spot clear
    assert inside_the_moved_base(moved) == 0
