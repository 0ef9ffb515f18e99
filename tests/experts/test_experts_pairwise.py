"""The pairwise gap: 0 on the flat level by construction, positive where validity reads the whole set."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from asp_gym.core import FailureReason, ValidityTable
from experts.pairwise import pairwise_facts, pairwise_gap, reachable_states
from tests.experts.test_expert_search import random_table


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 7), st.integers(0, 2**32 - 1))
def test_the_flat_rule_composes_exactly(n, seed):
    table = random_table(np.random.default_rng(seed), n)
    gap = pairwise_gap(table)
    assert gap.differ == 0 and gap.gap == 0.0
    facts = pairwise_facts(table)
    for s in reachable_states(table):
        for a in range(n):
            assert facts.composed(s, a) == table.is_valid(s, a)


def test_reachable_states_of_a_chain():
    # part 1 needs part 0, part 2 needs part 1 (support); everything reachable in order only
    reach = np.ones((3, 1), dtype=bool)
    table = ValidityTable(reach, np.zeros((3, 1), dtype=np.int64), np.array([2, 5, 2]),
                          np.array([True, False, False]))
    assert reachable_states(table) == [0, 1, 3, 7]
    gap = pairwise_gap(table)
    assert (gap.pairs, gap.differ) == (3 + 2 + 1, 0)


class _AtMostOneOfTwo:
    """A table-like rule that is not pairwise: parts 0 and 1 may not both precede part 2 (a budget of one)."""

    num_parts = 3

    def is_valid(self, state, a):
        if (state >> a) & 1:
            return False
        return not (a == 2 and state & 3 == 3)

    def reason(self, state, a):
        return (None, ()) if self.is_valid(state, a) else (FailureReason.OVER_HOLD_BUDGET, (0, 1))

    def free_variants(self, state, a):
        return (0,) if not (state >> a) & 1 else ()

    def valid_actions(self, state):
        return sum(1 << a for a in range(3) if self.is_valid(state, a))


def test_a_set_dependent_rule_has_a_gap_with_false_valid_pairs():
    gap = pairwise_gap(_AtMostOneOfTwo())
    # reachable non-full states: {}, {0}, {1}, {2}, {0,1}, {0,2}, {1,2}: 3 + 2*3 + 1*3 = 12 pairs; only ({0,1}, 2) differs
    assert (gap.pairs, gap.differ, gap.false_valid) == (12, 1, 1)
    assert abs(gap.gap - 1 / 12) < 1e-12
