"""The expert against the real 3D env: every complete order the expert finds replays to success through
``AssemblySeq3D-v0``, ExpertPolicy succeeds exactly on the feasible assemblies, and a frames3d dataset's
records (stored tables) drive the env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import asp_gym  # noqa: F401  (registers AssemblySeq3D-v0)
import experts
from asp_gym.generator3d import FrameGenerator
from experts import ExpertPolicy, GenerationConfig, generate_dataset, load_dataset


def run_order(env, assembly, order):
    _, info = env.reset(options={"assembly": assembly})
    for step, a in enumerate(order):
        assert info["action_mask"][a], (order, step)
        _, reward, terminated, truncated, info = env.step(a)
        assert info["failure"] is None and (terminated or truncated) == (step == len(order) - 1)
    return info


@pytest.fixture(scope="module")
def generated():
    gen, rng = FrameGenerator(min_parts=3, max_parts=6), np.random.default_rng(8)
    return [gen.sample(rng) for _ in range(8)]


def test_every_expert_order_replays_through_the_env(generated):
    env = gym.make("AssemblySeq3D-v0", min_parts=3, max_parts=6)
    feasible = 0
    for a in generated:
        sol = experts.solve(a)
        env.reset(options={"assembly": a})
        assert env.unwrapped.table == sol.table  # the env and the expert read the same facts
        for order in sol.sequences(limit=25):
            assert run_order(env, a, order)["is_success"]
        feasible += sol.feasible
        if not sol.feasible:  # the longest placeable order ends in a state with no valid action
            why = experts.explain_infeasible(a, table=sol.table, solution=sol)
            _, info = env.reset(options={"assembly": a})
            for step, p in enumerate(why.placed_order):
                _, _, terminated, _, info = env.step(p)
                last = step == len(why.placed_order) - 1
                assert info["failure"] == ("dead_end" if last else None) and terminated == last
            assert not info["action_mask"].any()  # a largest placeable set: nothing can follow
    assert 0 < feasible < len(generated)


@pytest.mark.parametrize("budget", [0, 1])
def test_expert_policy_succeeds_exactly_on_feasible_assemblies(generated, budget):
    env = gym.make("AssemblySeq3D-v0", min_parts=3, max_parts=6, hold_budget=budget)
    policy = ExpertPolicy(env, mode="sequence", seed=0)
    for a in generated:
        obs, info = env.reset(options={"assembly": a})
        feasible = policy.solution().feasible
        assert policy.solution().table.hold_budget == budget
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
            done = terminated or truncated
        assert bool(info["is_success"]) == feasible


def test_frames3d_records_drive_the_env(tmp_path):
    cfg = GenerationConfig(level="frames3d", infeasible_fraction=None, min_parts=3, max_parts=4, seed=2,
                           shard_size=4, workers=1)
    generate_dataset(tmp_path / "ds", 4, cfg, progress=False)
    records = list(load_dataset(tmp_path / "ds"))
    env = gym.make("AssemblySeq3D-v0", min_parts=3, max_parts=4, assemblies=records)
    policy = ExpertPolicy(env, mode="first")
    for rec in records:
        obs, info = env.reset(options={"assembly": rec.assembly})
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
            done = terminated or truncated
        assert bool(info["is_success"]) == rec.feasible
