"""The exact expert on the frames3d level: equal to brute force over every permutation, sequences that replay
through the table, and solve() dispatching on the assembly's level."""

from __future__ import annotations

import numpy as np
import pytest

import experts
from asp_gym.core3d import FramesValidityTable
from asp_gym.generator3d import FrameGenerator
from experts.checker_cache import CHECKERS
from tests._support import frames_tables as ft


def check_against_brute_force(table) -> experts.Solution:
    sol = experts.solve_table(table)
    orders, longest = experts.brute_force_replay(table)
    assert set(sol.sequences()) == orders
    assert sol.num_sequences == len(orders) and sol.feasible == bool(orders)
    assert max(s.bit_count() for s in sol.reachable_states()) == longest
    for order in orders:
        assert table.is_valid_sequence(order)
    for state in sol.reachable_states():  # expert actions: valid and completable, nothing else
        valid = table.valid_actions(state)
        assert sol.expert_action_mask(state) & ~valid == 0
        assert sol.valid_action_mask(state) == valid
    return sol


def test_hand_built_tables_known_answers():
    assert not check_against_brute_force(ft.bridge().with_hold_budget(0)).feasible
    sol = check_against_brute_force(ft.bridge())
    assert sol.feasible and all(o.index(2) < o.index(3) and o.index(2) < o.index(4) for o in sol.sequences())
    assert not check_against_brute_force(ft.cantilever()).feasible


@pytest.mark.parametrize("budget", [0, 1, 2])
def test_random_tables_equal_brute_force(budget):
    rng = np.random.default_rng(100 + budget)
    outcomes = set()
    for _ in range(60):
        n = int(rng.integers(2, 7))
        sol = check_against_brute_force(ft.random_table(rng, n, hold_budget=budget))
        outcomes.add(sol.feasible)
    assert outcomes == {True, False}


def test_numpy_search_on_a_frames_table_matches_python_search():
    # above 8 parts the layered search runs on valid_action_masks; it must agree with the per-state rule
    rng = np.random.default_rng(5)
    for _ in range(3):
        table = ft.random_table(rng, 9)
        sol = experts.solve_table(table)
        assert sol.num_sequences == sum(1 for _ in sol.sequences())
        for state in sol.reachable_states()[:200]:
            assert sol.valid_action_mask(state) == table.valid_actions(state)


@pytest.fixture(scope="module")
def generated():
    gen, rng = FrameGenerator(min_parts=3, max_parts=5), np.random.default_rng(3)
    return [gen.sample_with_kind(rng) for _ in range(6)]


def test_generated_assemblies_equal_brute_force(generated):
    feasible = set()
    for a, _ in generated:
        sol = experts.solve(a)
        assert isinstance(sol.table, FramesValidityTable) and sol.table.hold_budget == 1
        feasible.add(check_against_brute_force(sol.table).feasible)
    assert feasible == {True, False}


def test_solve_dispatches_on_the_level_and_takes_the_budget(generated):
    a = generated[0][0]
    zero = experts.solve(a, hold_budget=0)
    assert zero.table.hold_budget == 0
    assert zero.table == experts.solve(a).table.with_hold_budget(0)
    frames = CHECKERS.get(None, "frames3d")
    assert CHECKERS.get("iiwa7", "frames3d") is frames and CHECKERS.get(None, "flat") is not frames
    with pytest.raises(ValueError, match="hold_budget=-1"):
        experts.solve(a, hold_budget=-1)
    with pytest.raises(ValueError, match="level='3d'"):
        CHECKERS.get(None, "3d")
    with pytest.raises(ValueError, match="expected an asp_gym Assembly"):
        experts.solve(object())


def test_flat_assembly_refuses_a_hold_budget():
    from asp_gym.assembly import Assembly, Part
    from asp_gym.parts import PartType

    flat = Assembly((Part(PartType.LONG_PROFILE, 500.0, 0.0, 0.0),))
    with pytest.raises(ValueError, match="flat assembly holds nothing"):
        experts.solve(flat, hold_budget=0)
