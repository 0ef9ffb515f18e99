import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asp_gym import FailureReason, ValidityTable, parts_from_state, state_from_parts, successor


def table(reachable, blocked, neighbours, first):
    return ValidityTable(
        np.array(reachable, dtype=bool), np.array(blocked, dtype=np.int64),
        np.array(neighbours, dtype=np.int64), np.array(first, dtype=bool),
    )


def chain():
    """0 - 1 - 2 in a row; part 1 (middle) is blocked by 0 and 2 together in its only variant pair:
    variant 0 blocked by part 0, variant 1 blocked by part 2."""
    return table(
        reachable=[[True, False], [True, True], [True, False]],
        blocked=[[0, 0], [0b001, 0b100], [0, 0]],
        neighbours=[0b010, 0b101, 0b010],
        first=[True, True, False],
    )


def test_state_helpers():
    assert state_from_parts([0, 2, 5]) == 0b100101
    assert parts_from_state(0b100101) == (0, 2, 5)
    assert successor(0b1, 3) == 0b1001


def test_known_validity_and_reasons():
    t = chain()
    assert t.valid_action_list(0) == (0, 1)  # 2 may not go first
    assert t.reason(0, 2) == (FailureReason.UNSUPPORTED, ())
    assert t.valid_action_list(0b001) == (1,)  # 2 is not touching 0
    assert t.reason(0b001, 2) == (FailureReason.UNSUPPORTED, ())
    assert t.reason(0b001, 0) == (FailureReason.ALREADY_PLACED, ())
    assert t.reason(0b101, 1) == (FailureReason.BLOCKED, (0, 2))
    assert t.is_dead_end(0b101)
    assert t.reason(0, 7) == (FailureReason.NOT_A_PART, ())
    unreachable = table([[False]], [[0]], [0], [True])
    assert unreachable.reason(0, 0) == (FailureReason.UNREACHABLE, ())


def test_free_variants():
    t = chain()
    assert t.free_variants(0b001, 1) == (1,)
    assert t.free_variants(0b100, 1) == (0,)


def test_shape_errors():
    with pytest.raises(ValueError, match="blocked_by"):
        table([[True]], [[0, 0]], [0], [True])


@st.composite
def random_tables(draw):
    n = draw(st.integers(1, 7))
    k = draw(st.integers(1, 4))
    reach = draw(st.lists(st.lists(st.booleans(), min_size=k, max_size=k), min_size=n, max_size=n))
    blocked = draw(st.lists(st.lists(st.integers(0, 2**n - 1), min_size=k, max_size=k), min_size=n, max_size=n))
    nb = draw(st.lists(st.integers(0, 2**n - 1), min_size=n, max_size=n))
    first = draw(st.lists(st.booleans(), min_size=n, max_size=n))
    blocked = [[b & ~(1 << a) for b in row] for a, row in enumerate(blocked)]
    return table(reach, blocked, nb, first)


@settings(max_examples=60, deadline=None)
@given(random_tables())
def test_vectorised_masks_equal_scalar_validity(t):
    states = np.arange(1 << t.num_parts, dtype=np.int64)
    masks = t.valid_action_masks(states)
    for s in states:
        expect = [t.is_valid(int(s), a) for a in range(t.num_parts)]
        assert masks[s].tolist() == expect
        assert t.valid_actions(int(s)) == state_from_parts(a for a, v in enumerate(expect) if v)
        for a in range(t.num_parts):
            assert (t.reason(int(s), a)[0] is None) == expect[a]


def test_first_valid_order_of_a_known_table():
    t = chain()
    assert t.first_valid_order() == (0, 1, 2)
    assert t.first_valid_order(0b110) == (1, 2)  # exactly parts 1 and 2
    assert t.first_valid_order(0b101) is None  # part 2 touches only part 1
    assert t.first_valid_order(0) == ()


@settings(max_examples=60, deadline=None)
@given(random_tables())
def test_first_valid_order_is_the_smallest_complete_order(t):
    complete = [o for o in itertools.permutations(range(t.num_parts)) if t.is_valid_sequence(o)]
    assert t.first_valid_order() == min(complete, default=None)


def test_pickle_round_trip():
    import pickle

    t = chain()
    u = pickle.loads(pickle.dumps(t))
    assert u == t and u.valid_actions(0) == t.valid_actions(0)
