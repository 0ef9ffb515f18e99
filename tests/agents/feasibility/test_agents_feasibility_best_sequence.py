"""The best sequence score: the dynamic programme over all 2^N states and the planner's budgeted search
give the same score wherever both run; under a budget the search gives a lower bound, in bounded memory."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from random_validity import generated_assembly as assembly
from random_validity import random_validity

from agents.feasibility.best_sequence import EXACT_MAX_PARTS, best_sequence, exact_best_sequence
from agents.feasibility.inputs import best_sequence_score, best_validity_sequence
from agents.search import SearchConfig, search_sequences


def sequence_score(validity, a, sequence) -> float:
    """The min step probability along ``sequence`` (thesis Eq. 4.12), recomputed state by state."""
    s, ps = 0, []
    for part in sequence:
        ps.append(float(validity.valid_probabilities(a, [s])[0, part]))
        s |= 1 << part
    return min(ps) if ps else 1.0


@settings(max_examples=60, deadline=None)
@given(st.integers(3, 9), st.integers(0, 10_000), st.integers(0, 10_000))
def test_search_and_dynamic_programme_give_the_same_score(num_parts, assembly_seed, model_seed):
    a = assembly(num_parts, assembly_seed)
    vm = random_validity(model_seed)
    n = a.num_parts
    dp = exact_best_sequence(vm.valid_probabilities(a, range(1 << n)))
    searched = best_sequence(lambda states: vm.valid_probabilities(a, states), n, max_states=1 << 20)
    assert searched.exact and dp.exact
    assert searched.score == dp.score  # the same float: min/max of the same probabilities
    assert searched.upper_bound == searched.score
    assert sorted(searched.sequence) == list(range(n)) and sorted(dp.sequence) == list(range(n))
    assert sequence_score(vm, a, searched.sequence) == searched.score
    assert sequence_score(vm, a, dp.sequence) == dp.score
    # and the planner's own search at threshold 0 (all orders) agrees
    plan = search_sequences(lambda states: vm.valid_probabilities(a, states), n, threshold=0.0,
                            config=SearchConfig(max_sequences=1))
    assert plan.best.score == dp.score


@settings(max_examples=25, deadline=None)
@given(st.integers(6, 9), st.integers(0, 10_000), st.integers(0, 10_000), st.integers(1, 40))
def test_a_cut_search_gives_a_lower_bound_with_an_order_that_reaches_it(num_parts, assembly_seed, model_seed,
                                                                       budget):
    a = assembly(num_parts, assembly_seed)
    vm = random_validity(model_seed)
    n = a.num_parts
    best = exact_best_sequence(vm.valid_probabilities(a, range(1 << n))).score
    got = best_sequence(lambda states: vm.valid_probabilities(a, states), n, max_states=budget)
    assert got.score <= best <= got.upper_bound
    assert got.states <= budget
    if got.sequence:
        assert sorted(got.sequence) == list(range(n)) and sequence_score(vm, a, got.sequence) == got.score
    else:
        assert got.score == 0.0 and not got.exact
    if got.exact:
        assert got.score == best


def test_a_24_part_assembly_is_scored_within_the_budget():
    """2^24 states would need gigabytes; the search evaluates at most its budget of them."""
    a = assembly(24, 0)
    vm = random_validity(1)
    calls = []

    def step(states):
        calls.append(len(states))
        return vm.valid_probabilities(a, states)

    got = best_sequence(step, 24, max_states=3000)
    assert sum(calls) <= 3000 and got.states <= 3000
    assert sorted(got.sequence) == list(range(24))
    assert sequence_score(vm, a, got.sequence) == pytest.approx(got.score, abs=1e-12)
    assert 0.0 <= got.score <= got.upper_bound <= 1.0
    assert best_sequence_score(vm, a, max_states=3000) == got.score
    assert best_validity_sequence(vm, a, max_states=3000) == got


def test_small_assemblies_use_the_exact_programme():
    a = assembly(EXACT_MAX_PARTS, 2)
    vm = random_validity(3)
    got = best_validity_sequence(vm, a, max_states=1)  # the budget does not apply to the exact programme
    assert got.exact and got.states == 1 << EXACT_MAX_PARTS


def test_budget_must_be_a_positive_integer():
    with pytest.raises(ValueError, match="max_states=0 must be an integer >= 1"):
        best_sequence(lambda states: np.zeros((len(states), 3)), 3, max_states=0)
