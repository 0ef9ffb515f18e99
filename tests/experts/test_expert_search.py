"""The exact search on hand-built validity tables (pure, no MuJoCo): known answers and brute force."""

from __future__ import annotations

import itertools
import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import experts.search as search
from asp_gym.core import ValidityTable, state_from_parts
from experts import Solution, brute_force_replay, brute_force_sequences, solve_table


def make_table(n, neighbours, first, variants=None):
    """A table from per-part neighbour lists, first-allowed flags and per-part lists of variants, each
    variant ``None`` (unreachable) or a collection of blocking parts (default: one free variant)."""
    if variants is None:
        variants = [[()] for _ in range(n)]
    k = max(1, max(len(v) for v in variants))
    reach = np.zeros((n, k), dtype=bool)
    blocked = np.zeros((n, k), dtype=np.int64)
    for a, vs in enumerate(variants):
        for j, v in enumerate(vs):
            if v is not None:
                reach[a, j] = True
                blocked[a, j] = state_from_parts(v)
    nbrs = np.array([state_from_parts(neighbours[a]) for a in range(n)], dtype=np.int64)
    return ValidityTable(reach, blocked, nbrs, np.array(first, dtype=bool))


def chain(n, first=None):
    nb = [[j for j in (i - 1, i + 1) if 0 <= j < n] for i in range(n)]
    return make_table(n, nb, [True] * n if first is None else first)


def brute_force_continuations(table, state):
    """Complete orders of the remaining parts from ``state`` (brute force over their permutations)."""
    rest = [a for a in range(table.num_parts) if not (state >> a) & 1]
    out = []
    for order in itertools.permutations(rest):
        s = state
        for a in order:
            if not table.is_valid(s, a):
                break
            s |= 1 << a
        else:
            out.append(order)
    return out


# ---------------------------------------------------------------------------- known answers
def test_three_part_chain_with_fixed_start():
    sol = solve_table(chain(3, first=[True, False, False]))
    assert sol.feasible and sol.num_sequences == 1
    assert list(sol.sequences()) == [(0, 1, 2)]
    assert brute_force_replay(chain(3, first=[True, False, False])) == ({(0, 1, 2)}, 3)
    assert sol.expert_actions([]) == {0}
    assert sol.expert_actions([0]) == {1}
    assert sol.expert_actions([0, 1]) == {2}
    assert sol.expert_actions(0b111) == frozenset()
    assert sol.expert_states() == [0b000, 0b001, 0b011]
    assert sol.failure_states() == []


def test_three_part_chain_free_start():
    # support rule: every later part must touch a placed one
    sol = solve_table(chain(3))
    expected = [(0, 1, 2), (1, 0, 2), (1, 2, 0), (2, 1, 0)]
    assert list(sol.sequences()) == expected
    assert sol.num_sequences == 4 and sol.count(0) == 4
    assert sol.expert_actions(()) == {0, 1, 2}
    assert sol.expert_actions((1,)) == {0, 2}
    assert sol.count((1,)) == 2 and sol.count((0,)) == 1
    assert sol.expert_action_mask(0b010) == 0b101
    assert sol.state_counts() == {0: 4, 1: 1, 2: 2, 4: 1, 3: 1, 6: 1, 7: 1}


def test_blocking_cycle_is_infeasible_with_known_failure_states():
    # part a is blocked by part a+1 (mod 3): whichever part comes last is blocked
    n = 3
    tbl = make_table(n, [[1, 2], [0, 2], [0, 1]], [True] * 3, [[((a + 1) % n,)] for a in range(n)])
    sol = solve_table(tbl)
    assert not sol.feasible and sol.num_sequences == 0
    assert list(sol.sequences()) == [] and sol.sample_sequences(np.random.default_rng(0), 5) == []
    assert sol.expert_states() == []
    assert sol.expert_actions(()) == frozenset()
    assert sol.failure_states() == [0b011, 0b101, 0b110]
    assert sorted(sol.failure_sequences()) == [(0, 1), (1, 2), (2, 0)]
    assert sol.num_failure_sequences == 3
    assert brute_force_sequences(tbl) == set()
    assert brute_force_replay(tbl) == (set(), 2)  # every order stops after two parts


def test_nothing_placeable_first():
    sol = solve_table(chain(3, first=[False] * 3))
    assert not sol.feasible
    assert sol.failure_states() == [0]
    assert list(sol.failure_sequences()) == [()]
    assert sol.num_reachable_states == 1


def test_unreachable_part_makes_it_infeasible():
    tbl = make_table(3, [[1], [0, 2], [1]], [True] * 3, [[()], [()], [None, None]])
    sol = solve_table(tbl)
    assert not sol.feasible
    assert sol.failure_states() == [0b011]


def test_alternative_grasp_variant_rescues_a_placement():
    # part 2 has two variants: one blocked by part 0, one blocked by part 1; one of them stays free
    # as long as 0 and 1 are not both placed, so part 2 must come before the last of them
    tbl = make_table(3, [[1, 2], [0, 2], [0, 1]], [True] * 3, [[()], [()], [(0,), (1,)]])
    sol = solve_table(tbl)
    assert set(sol.sequences()) == {o for o in itertools.permutations(range(3)) if o[2] != 2}


def test_single_part():
    sol = solve_table(make_table(1, [[]], [True]))
    assert sol.feasible and list(sol.sequences()) == [(0,)] and sol.expert_states() == [0]


def test_counts_match_brute_force_on_every_state():
    rng = np.random.default_rng(3)
    for _ in range(20):
        tbl = random_table(rng, int(rng.integers(2, 7)))
        sol = solve_table(tbl)
        for state in range(tbl.full_state + 1):  # every state, reachable from empty or not
            conts = brute_force_continuations(tbl, state)
            assert sol.count(state) == len(conts)
            assert sol.expert_actions(state) == {c[0] for c in conts if c}


def test_placed_argument_validation():
    sol = solve_table(chain(3))
    with pytest.raises(ValueError, match="not a part index"):
        sol.expert_actions([3])
    with pytest.raises(ValueError, match="outside"):
        sol.count(0b1000)
    with pytest.raises(ValueError):
        list(sol.sequences(limit=-1))
    with pytest.raises(IndexError):
        sol.sequence(4)


def test_sequences_limit_and_rank():
    sol = solve_table(chain(4))
    allseq = list(sol.sequences())
    assert list(sol.sequences(limit=3)) == allseq[:3]
    assert [sol.sequence(i) for i in range(sol.num_sequences)] == allseq


def test_sampling_is_uniform():
    sol = solve_table(chain(4))  # 8 orders
    assert sol.num_sequences == 8
    draws = sol.sample_sequences(np.random.default_rng(0), 8000)
    freq = Counter(draws)
    assert set(freq) == set(sol.sequences())
    # each order ~1000 +- 3 sigma (sigma ~ 30)
    assert all(abs(c - 1000) < 120 for c in freq.values()), freq
    again = sol.sample_sequences(np.random.default_rng(0), 8000)
    assert draws == again


def test_uniform_int_beyond_int64():
    rng = np.random.default_rng(1)
    n = 3 * 2**80 + 7
    xs = [search._uniform_int(rng, n) for _ in range(2000)]
    assert all(0 <= x < n for x in xs)
    assert 0.4 < np.mean([x / n for x in xs]) < 0.6


def test_fifteen_part_count_is_exact():
    # complete contact graph, any part first, nothing blocks: every one of the 15! orders works
    # (the speed of this is measured by benchmarks/expert_throughput.py, not asserted here)
    n = 15
    tbl = make_table(n, [[j for j in range(n) if j != i] for i in range(n)], [True] * n)
    sol = solve_table(tbl)
    assert sol.num_sequences == math.factorial(15) and isinstance(sol.num_sequences, int)
    assert sol.num_reachable_states == 2**15
    assert len(list(sol.sequences(limit=10))) == 10
    assert len(sol.sample_sequences(np.random.default_rng(0), 3)) == 3


@pytest.mark.parametrize("python_max, int64_max", [(0, 20), (0, 0), (99, 20), (99, 0)])
def test_search_variants_agree(monkeypatch, python_max, int64_max):
    """The Python-int and numpy layered searches, with int64 or Python-object counts, agree."""
    rng = np.random.default_rng(5)
    tables = [random_table(rng, int(rng.integers(1, 11))) for _ in range(30)]
    fast = [solve_table(t) for t in tables]
    monkeypatch.setattr(search, "_PYTHON_MAX_PARTS", python_max)
    monkeypatch.setattr(search, "_INT64_MAX_PARTS", int64_max)
    for t, a in zip(tables, fast, strict=True):
        b = solve_table(t)
        assert b._counts[0].dtype == (object if int64_max == 0 else np.int64)
        assert (a.num_sequences, a.num_failure_sequences) == (b.num_sequences, b.num_failure_sequences)
        assert a.state_counts() == b.state_counts()
        assert a.expert_states() == b.expert_states() and a.failure_states() == b.failure_states()
        assert [a.expert_action_mask(s) for s in a.reachable_states()] == [
            b.expert_action_mask(s) for s in b.reachable_states()]


def test_repr():
    assert "num_sequences=4" in repr(solve_table(chain(3)))


# ---------------------------------------------------------------------------- property: brute force
def random_table(rng: np.random.Generator, n: int, k: int = 3) -> ValidityTable:
    reach = rng.random((n, k)) < 0.8
    blocked = np.zeros((n, k), dtype=np.int64)
    for a in range(n):
        for j in range(k):
            blocked[a, j] = state_from_parts(o for o in range(n) if o != a and rng.random() < 0.2)
    nbrs = np.zeros(n, dtype=np.int64)
    for a in range(1, n):  # random spanning tree plus a few extra contacts
        o = int(rng.integers(a))
        nbrs[a] |= 1 << o
        nbrs[o] |= 1 << a
    for _ in range(n):
        a, o = (int(x) for x in rng.integers(n, size=2))
        if a != o:
            nbrs[a] |= 1 << o
            nbrs[o] |= 1 << a
    return ValidityTable(reach, blocked, nbrs, rng.random(n) < 0.7)


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 6), st.integers(0, 2**32 - 1))
def test_solution_agrees_with_brute_force(n, seed):
    tbl = random_table(np.random.default_rng(seed), n)
    sol: Solution = solve_table(tbl)
    bf = brute_force_sequences(tbl)
    seqs = list(sol.sequences())
    assert seqs == sorted(bf)  # same set, lexicographic, no duplicates
    assert sol.num_sequences == len(bf) and sol.feasible == bool(bf)
    assert brute_force_replay(tbl) == (bf, max(s.bit_count() for s in sol.reachable_states()))
    # expert actions of every prefix = next parts of the complete orders with that prefix
    nxt: dict[tuple, set] = {}
    for s in bf:
        for i in range(n):
            nxt.setdefault(s[:i], set()).add(s[i])
    for prefix, parts in nxt.items():
        assert sol.expert_actions(prefix) == parts
        assert sol.count(prefix) == sum(1 for s in bf if s[: len(prefix)] == prefix)
    assert set(sol.expert_states()) == {state_from_parts(p) for p in nxt}
    assert [bin(s).count("1") for s in sol.expert_states()] == sorted(bin(s).count("1") for s in sol.expert_states())
    # failure states / orders: replays that stop with parts left and nothing placeable
    fails, fail_orders = set(), set()
    for order in itertools.permutations(range(n)):
        s, pre = 0, []
        for a in order:
            if not tbl.is_valid(s, a):
                break
            s |= 1 << a
            pre.append(a)
        if s != tbl.full_state and tbl.valid_actions(s) == 0:
            fails.add(s)
            fail_orders.add(tuple(pre))
    assert set(sol.failure_states()) == fails
    assert sorted(sol.failure_sequences()) == sorted(fail_orders)
    assert sol.num_failure_sequences == len(fail_orders)
    if bf:
        assert set(sol.sample_sequences(np.random.default_rng(seed), 5)) <= bf
