"""The cached validity table must equal the direct MuJoCo check on random states."""

import numpy as np
import pytest
from helpers import flanked, t_joint_with_bracket

from asp_gym import AssemblyGenerator
from asp_gym.core import FailureReason
from asp_gym.sim.checker import PlacementChecker


@pytest.fixture(scope="module")
def checker():
    return PlacementChecker()


def _assemblies():
    rng = np.random.default_rng(123)
    gen = AssemblyGenerator(min_parts=4, max_parts=7)
    return [flanked(), t_joint_with_bracket()] + [gen.sample(rng) for _ in range(5)]


@pytest.mark.parametrize("index", range(7))
def test_cached_table_equals_direct_check(checker, index):
    a = _assemblies()[index]
    table = checker.table(a)
    rng = np.random.default_rng(index)
    n = a.num_parts
    states = {0, table.full_state} | {int(s) for s in rng.integers(0, 1 << n, size=6)}
    checked = 0
    for s in sorted(states):
        placed = [i for i in range(n) if (s >> i) & 1]
        for target in range(n):
            if (s >> target) & 1:
                continue
            direct = checker.check_direct(a, placed, target)
            assert direct.valid == table.is_valid(s, target), (a.to_json(), placed, target)
            assert direct.free_variants == table.free_variants(s, target)
            assert direct.reason == table.reason(s, target)[0]
            if direct.reason == FailureReason.BLOCKED:
                assert set(direct.blocking_parts) == set(table.reason(s, target)[1])
            checked += 1
    assert checked > 0


def test_blocked_sets_name_only_other_parts(checker):
    a = _assemblies()[3]
    t = checker.table(a)
    for i in range(a.num_parts):
        assert not (t.blocked_by[i] & (1 << i)).any()
        assert not t.blocked_by[i][~t.reachable[i]].any()


def test_rows_subset_match_full_table(checker):
    a = _assemblies()[4]
    full = checker.table(a)
    part = checker.table(a, parts=[1, 3])
    for i in (1, 3):
        assert np.array_equal(full.reachable[i], part.reachable[i])
        assert np.array_equal(full.blocked_by[i], part.blocked_by[i])


def test_second_robot_changes_feasibility():
    """The same assemblies give different validity tables when the base moves."""
    rng = np.random.default_rng(5)
    gen = AssemblyGenerator(min_parts=5, max_parts=7)
    base, moved = PlacementChecker("iiwa7"), PlacementChecker("iiwa7_offset")
    differ = 0
    for _ in range(6):
        a = gen.sample(rng)
        if base.table(a) != moved.table(a):
            differ += 1
    assert differ >= 3


def test_a_base_moved_under_the_assembly_is_refused_before_any_check():
    from asp_gym.assembly import Assembly, Part
    from asp_gym.errors import InvalidAssemblyError
    from asp_gym.parts import PartType
    from asp_gym.sim.robot import get_robot

    a = Assembly((Part(PartType.LONG_PROFILE, 500.0, 0.0, 90), Part(PartType.SHORT_PROFILE, 520.0, 0.0, 90)))
    PlacementChecker(get_robot("iiwa7").with_base((0.05, 0.0, 0.0))).check_keepout(a)  # 440 mm away: fine
    moved = PlacementChecker(get_robot("iiwa7").with_base((0.45, 0.0, 0.0)))
    with pytest.raises(InvalidAssemblyError, match=r"part \d \(canonical numbering\): footprint comes within 120 mm "
                                                   r"of the base of robot 'iiwa7' at \(450, 0\) mm"):
        moved.table(a)
