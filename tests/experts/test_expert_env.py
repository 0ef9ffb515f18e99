"""The expert against the real env: brute-force replay of all N! orders through ``AssemblySeq-v0``."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest
from helpers import replay, successful_orders
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import asp_gym  # noqa: F401  (registers AssemblySeq-v0)
from asp_gym.generator import AssemblyGenerator
from asp_gym.sim.checker import PlacementChecker
from experts import ExpertPolicy, solve, solve_table

MAX_PARTS = 7
_CHECKER = PlacementChecker()


def make_env(assembly=None):
    return gym.make("AssemblySeq-v0", max_parts=MAX_PARTS, assemblies=None if assembly is None else [assembly])


def find_assembly(n, feasible, seed=0):
    gen = AssemblyGenerator(min_parts=n, max_parts=n)
    rng = np.random.default_rng(seed)
    for _ in range(200):
        a = gen.generate(n, rng)
        if solve(a, checker=_CHECKER).feasible == feasible:
            return a
    raise AssertionError(f"no {'feasible' if feasible else 'infeasible'} {n}-part assembly found")


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(3, 6), st.integers(0, 2**32 - 1))
def test_expert_equals_brute_force_env_replay(n, seed):
    assembly = AssemblyGenerator(min_parts=3, max_parts=6).generate(n, np.random.default_rng(seed))
    sol = solve(assembly)  # the process's cached checker (experts.checker_cache), not the env's
    env = make_env(assembly)
    ok = successful_orders(env, assembly)
    env.close()
    assert set(sol.sequences()) == ok
    assert sol.num_sequences == len(ok) and sol.feasible == bool(ok)
    nxt: dict[tuple, set] = {}
    for s in ok:
        for i in range(n):
            nxt.setdefault(s[:i], set()).add(s[i])
    for prefix, parts in nxt.items():
        assert sol.expert_actions(prefix) == parts


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_feasible_assembly_orders_equal_env_replay(n):
    a = find_assembly(n, feasible=True, seed=100 + n)
    env = make_env(a)
    ok = successful_orders(env, a)
    sol = solve(a, checker=_CHECKER)
    assert ok and list(sol.sequences()) == sorted(ok)
    for state in sol.expert_states():
        placed = [i for i in range(n) if (state >> i) & 1]
        assert sol.expert_actions(placed) <= set(np.flatnonzero(env.unwrapped.table.valid_action_masks(
            np.array([state]))[0]).tolist())


def test_every_order_of_an_infeasible_assembly_fails():
    a = find_assembly(6, feasible=False)
    sol = solve(a, checker=_CHECKER)
    env = make_env(a)
    failures = set()
    for order in itertools.permutations(range(a.num_parts)):
        info = replay(env, a, order)
        assert not info["is_success"]
        assert info["failure"] in {"dead_end", "unreachable", "blocked", "unsupported"}
        failures.add(frozenset(info["placed"]) if info["failure"] == "dead_end" else None)
    # the dead ends the env reports are exactly the expert's failure states
    dead = {s for s in failures if s is not None}
    assert {sum(1 << i for i in s) for s in dead} == set(sol.failure_states()) - {0}
    assert sol.failure_states() and sol.expert_states() == []


@pytest.mark.parametrize("n", [4, 7])
def test_sampled_sequences_replay_to_success(n):
    a = find_assembly(n, feasible=True, seed=n)
    sol = solve(a, checker=_CHECKER)
    env = make_env(a)
    for seq in sol.sample_sequences(np.random.default_rng(0), 25):
        info = replay(env, a, seq)
        assert info["is_success"], (seq, info)
    for seq in sol.sequences(limit=50):
        assert replay(env, a, seq)["is_success"]


def test_env_table_equals_checker_table():
    a = find_assembly(5, feasible=True, seed=1)
    env = make_env(a)
    env.reset(options={"assembly": a})
    assert env.unwrapped.table == _CHECKER.table(a)
    assert solve_table(env.unwrapped.table).num_sequences == solve(a).num_sequences


@pytest.mark.parametrize("mode", ["uniform", "first", "sequence"])
def test_expert_policy_succeeds_on_feasible_assemblies(mode):
    gen = AssemblyGenerator(min_parts=3, max_parts=MAX_PARTS)
    rng = np.random.default_rng(11)
    assemblies = [gen.sample(rng) for _ in range(12)]
    env = make_env()
    policy = ExpertPolicy(env, mode=mode, seed=0)
    n_feasible = 0
    for a in assemblies:
        obs, info = env.reset(options={"assembly": a})
        policy.reset()
        sol = policy.solution()
        done, order = False, []
        while not done:
            action = policy.act(obs, info)
            order.append(action)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        assert info["is_success"] == sol.feasible
        n_feasible += sol.feasible
        if sol.feasible and mode == "first":
            assert tuple(order) == sol.sequence(0)
        if not sol.feasible:  # it still only took valid actions until a dead end (or had none)
            assert info["failure"] in ("dead_end", "unreachable", "unsupported", "blocked")
    assert n_feasible >= 3
    env.close()


def test_expert_policy_falls_back_to_a_valid_action_when_infeasible():
    a = find_assembly(6, feasible=False, seed=2)
    env = make_env(a)
    obs, info = env.reset(options={"assembly": a})
    policy = ExpertPolicy(env, seed=0)
    action = policy.act(obs, info)
    mask = info["action_mask"]
    assert (mask[action] == 1) if mask.any() else action == 0
    assert policy.solution() is policy.solution()  # cached per assembly


def test_expert_policy_rejects_unknown_mode():
    with pytest.raises(ValueError, match="mode"):
        ExpertPolicy(make_env(), mode="best")


def test_solve_other_robot():
    a = find_assembly(4, feasible=True, seed=3)
    sol = solve(a, robot="iiwa7_offset")
    assert sol.num_parts == 4 and sol.table.num_parts == 4
