import copy
import itertools
import pickle

import numpy as np
import pytest
from frames_tables import bridge, cantilever, random_table, two_cantilevers
from hypothesis import given, settings
from hypothesis import strategies as st

from asp_gym import FailureReason, ValidityTable
from asp_gym.core3d import FramesValidityTable

R = FailureReason


def spec_valid(t: FramesValidityTable, s: int, a: int) -> bool:
    """The SPEC3D formula, term by term, straight from the arrays."""
    full = (1 << t.num_parts) - 1
    after = s | (1 << a)
    holders = t.stability.holder_parts(s)
    free = any(t.reachable[a, k] and not (int(t.blocked_by[a, k]) & s)
               and not (int(t.holder_blocked[a, k]) & holders) for k in range(t.reachable.shape[1]))
    return (not (s >> a) & 1 and (bool(t.grounded[a]) or bool(int(t.neighbours[a]) & s)) and free
            and t.stability.num_held(after) <= t.hold_budget
            and (after != full or t.stability.num_held(after) == 0))


def test_levels():
    assert FramesValidityTable.level == "frames3d" and bridge().level == "frames3d"
    assert ValidityTable.level == "flat"


def test_bridge_needs_a_holder():
    t = bridge()
    assert t.hold_budget == 1
    assert t.valid_action_list(0) == (0, 1)  # only the posts are grounded
    assert t.reason(0, 2) == (R.UNSUPPORTED, ())
    assert t.reason(0b11000 | 0b11, 2) == (R.BLOCKED, (3, 4))
    assert t.first_valid_order() == (0, 1, 2, 3, 4)
    assert t.is_valid_sequence((1, 0, 2, 4, 3))
    assert not t.is_valid_sequence((0, 3, 1, 4, 2))  # the brackets first block the beam's descent
    t0 = t.with_hold_budget(0)
    assert t0.hold_budget == 0 and t0.first_valid_order() is None
    assert t0.reason(0b11, 2) == (R.UNSTABLE, (2,))  # the beam alone between the posts' sides
    assert t0.valid_action_list(0b11) == (3, 4)  # brackets bolted to posts stand
    assert t0.is_dead_end(0b11011) and not t0.is_dead_end(0b1011) and not t.is_dead_end(0b111)


def test_cantilever_is_unstable_at_the_last_step():
    t = cantilever()
    assert t.first_valid_order() is None
    assert t.valid_action_list(0) == (0,)
    assert t.reason(0b01, 1) == (R.UNSTABLE, (1,))
    assert t.is_dead_end(0b01)
    assert t.first_valid_order(target=0b01) == (0,)


def test_over_budget_and_holder_blocks():
    t = two_cantilevers()
    assert t.is_valid(0b001, 2)  # one cantilever held: within the budget
    assert t.reason(0b101, 4) == (R.HOLDER_BLOCKS, (2,))
    assert t.free_variants(0b101, 4) == () and t.free_variants(0b001, 4) == (0,)
    assert t.is_valid(0b001, 4)  # no holder yet
    assert t.reason(0b111, 3) == (R.OVER_HOLD_BUDGET, (2, 3))
    assert t.with_hold_budget(0).reason(0b111, 3) == (R.UNSTABLE, (2, 3))
    assert t.with_hold_budget(2).is_valid(0b111, 3)
    assert t.first_valid_order() is None
    assert t.reason(0b1111, 9) == (R.NOT_A_PART, ()) and t.reason(0b1111, 0) == (R.ALREADY_PLACED, ())


def test_unreachable_reason():
    t = bridge()
    arrays = t.to_arrays()
    arrays["reachable"] = arrays["reachable"].copy()
    arrays["reachable"][3] = False
    assert FramesValidityTable.from_arrays(arrays).reason(0b1, 3) == (R.UNREACHABLE, ())


def _brute_first_order(t: FramesValidityTable):
    for perm in itertools.permutations(range(t.num_parts)):  # lexicographic order
        if _brute_valid_sequence(t, perm):
            return perm
    return None


def _brute_valid_sequence(t: FramesValidityTable, seq) -> bool:
    s = 0
    for a in seq:
        if not spec_valid(t, s, a):
            return False
        s |= 1 << a
    return s == (1 << t.num_parts) - 1


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 6), st.integers(0, 2))
def test_random_tables_agree_with_the_formula_and_brute_force(seed, n, budget):
    rng = np.random.default_rng(seed)
    t = random_table(rng, n, hold_budget=budget)
    states = np.arange(1 << n, dtype=np.int64)
    masks = t.valid_action_masks(states)
    for s in range(1 << n):
        expect = [spec_valid(t, s, a) for a in range(n)]
        assert masks[s].tolist() == expect
        assert t.valid_actions(s) == sum(1 << a for a in range(n) if expect[a])
        for a in range(n):
            why, culprits = t.reason(s, a)
            assert (why is None) == expect[a]
            holders = t.stability.holder_parts(s)
            assert t.free_variants(s, a) == tuple(
                k for k in range(2) if t.reachable[a, k] and not (int(t.blocked_by[a, k]) & s)
                and not (int(t.holder_blocked[a, k]) & holders))
            if why in (R.UNREACHABLE, R.BLOCKED, R.HOLDER_BLOCKS):
                assert t.free_variants(s, a) == ()
            if why in (R.BLOCKED, R.HOLDER_BLOCKS, R.OVER_HOLD_BUDGET, R.UNSTABLE):
                assert culprits
    order = t.first_valid_order()
    assert order == _brute_first_order(t)
    for perm in itertools.permutations(range(n)):
        assert t.is_valid_sequence(perm) == _brute_valid_sequence(t, perm)


def test_arrays_pickle_eq_hash():
    t = random_table(np.random.default_rng(7), 6, hold_budget=2)
    arrays = t.to_arrays()
    assert all(isinstance(v, np.ndarray) for v in arrays.values())
    assert int(arrays["hold_budget"]) == 2 and "stability_patches" in arrays
    again = FramesValidityTable.from_arrays(arrays)
    assert again == t and hash(again) == hash(t)
    restored = pickle.loads(pickle.dumps(t))
    assert restored == t
    assert [restored.valid_actions(s) for s in range(64)] == [t.valid_actions(s) for s in range(64)]
    named = FramesValidityTable(t.reachable, t.blocked_by, t.holder_blocked, t.neighbours, t.grounded,
                                t.stability, 2, variant_names=(("top", "slide+x"),) * 6)
    for copy_ in (copy.deepcopy(named), pickle.loads(pickle.dumps(named))):
        assert copy_ == t and copy_.variant_names == named.variant_names and copy_.hold_budget == 2
    assert t.with_hold_budget(1) != t
    assert t.with_hold_budget(2) == t


def test_bad_inputs_raise():
    t = bridge()
    with pytest.raises(ValueError, match="hold_budget"):
        t.with_hold_budget(-1)
    arrays = t.to_arrays()
    with pytest.raises(ValueError, match="holder_blocked"):
        FramesValidityTable.from_arrays({**arrays, "holder_blocked": np.zeros((5, 2), dtype=np.int64)})
    with pytest.raises(ValueError, match="stability"):
        FramesValidityTable(t.reachable[:4], t.blocked_by[:4], t.holder_blocked[:4], t.neighbours[:4],
                            t.grounded[:4], t.stability)


def test_random_tables_mix_feasible_and_infeasible():
    # The property test above is only as good as its tables: both answers and every reason must occur.
    feasible, reasons = 0, set()
    for seed in range(120):
        rng = np.random.default_rng(seed)
        t = random_table(rng, 5, hold_budget=seed % 3)
        feasible += t.first_valid_order() is not None
        reasons |= {t.reason(s, a)[0] for s in range(32) for a in range(5)}
    assert 15 <= feasible <= 105
    assert reasons == {None, R.ALREADY_PLACED, R.UNREACHABLE, R.UNSUPPORTED, R.BLOCKED, R.HOLDER_BLOCKS,
                       R.OVER_HOLD_BUDGET, R.UNSTABLE}
