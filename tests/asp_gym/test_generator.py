import numpy as np
import pytest

from asp_gym import AssemblyGenerator, PartType
from asp_gym.parts import FLAT_PART_TYPES


def test_same_seed_same_assemblies():
    g = AssemblyGenerator()
    a = [g.sample(np.random.default_rng(7)) for _ in range(2)]
    assert a[0] == a[1]
    b = [g.sample(np.random.default_rng(s)) for s in range(20)]
    assert len(set(b)) > 15


def test_sizes_and_types():
    g = AssemblyGenerator(min_parts=3, max_parts=7)
    rng = np.random.default_rng(0)
    sizes, types = [], []
    for _ in range(200):
        a = g.sample(rng)
        sizes.append(a.num_parts)
        types += [p.type for p in a.parts]
    assert set(sizes) == {3, 4, 5, 6, 7}
    assert {PartType(t) for t in types} == set(FLAT_PART_TYPES)


def test_fifteen_parts_grid_aligned():
    g = AssemblyGenerator(min_parts=15, max_parts=15)
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = g.sample(rng)
        assert a.num_parts == 15
        assert all(p.x_mm % 10 == 0 and p.y_mm % 10 == 0 for p in a.parts)


def test_bad_arguments():
    with pytest.raises(ValueError, match="min_parts"):
        AssemblyGenerator(min_parts=5, max_parts=3)
    with pytest.raises(ValueError, match="mode"):
        AssemblyGenerator(mode="magic")


def _completable(table) -> bool:
    """Depth-first search for one complete order (independent of the expert package)."""
    seen = set()

    def dfs(s):
        if s == table.full_state:
            return True
        if s in seen:
            return False
        seen.add(s)
        return any(dfs(s | 1 << a) for a in table.valid_action_list(s))

    return dfs(0)


def test_feasible_mode_gives_feasible_assemblies_at_any_size():
    from asp_gym.sim.checker import PlacementChecker

    checker = PlacementChecker()
    rng = np.random.default_rng(3)
    for n in (5, 12):
        gen = AssemblyGenerator(min_parts=n, max_parts=n, mode="feasible")
        for _ in range(3):
            a = gen.sample(rng)
            assert a.num_parts == n
            assert _completable(checker.table(a))


def test_natural_mode_mixes_feasible_and_infeasible():
    from asp_gym.sim.checker import PlacementChecker

    checker = PlacementChecker()
    rng = np.random.default_rng(4)
    gen = AssemblyGenerator(min_parts=5, max_parts=7)
    flags = [_completable(checker.table(gen.sample(rng))) for _ in range(30)]
    assert 0 < sum(flags) < len(flags)


@pytest.mark.parametrize(("kwargs", "match"), [
    (dict(max_parts=30), r"max_parts=30: must be an integer in \[1, 24\]"),  # issue 10: a RuntimeError before
    (dict(min_parts=0), r"min_parts=0: must be an integer"),
    (dict(min_parts=2.5), r"min_parts=2.5: must be an integer"),
    (dict(max_parts=True), r"max_parts=True: must be an integer"),
    (dict(type_weights=(1, float("nan"), 1)), "type_weights"),
    (dict(type_weights=(0, 0, 0)), "type_weights"),
    (dict(candidates=0), "candidates=0"),
    (dict(bracket_corner_bias=1.5), "bracket_corner_bias=1.5"),
    (dict(radius_mm=(600.0, 500.0)), "radius_mm"),
    (dict(bearing_deg=(10.0, float("inf"))), "bearing_deg"),
])
def test_arguments_are_checked_on_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AssemblyGenerator(**kwargs)


def test_generate_checks_the_size():
    with pytest.raises(ValueError, match=r"num_parts=25: must be an integer in \[1, 24\]"):
        AssemblyGenerator().generate(25, np.random.default_rng(0))
