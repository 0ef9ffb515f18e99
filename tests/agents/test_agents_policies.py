"""The policy protocol, baseline policies, BCPolicy.act and evaluate() on the real env."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import toy_assemblies

import agents
import asp_gym  # noqa: F401  (registers AssemblySeq-v0)
import experts
from agents.model import GraphAssemblyNetwork


@pytest.fixture(scope="module")
def env():
    e = gym.make("AssemblySeq-v0", max_parts=7, assemblies=toy_assemblies())
    yield e
    e.close()


def test_protocol_membership():
    assert isinstance(agents.RandomPolicy(0), agents.Policy)
    assert isinstance(agents.MaskedRandomPolicy(0), agents.Policy)
    assert isinstance(agents.BCPolicy(GraphAssemblyNetwork(hidden_channels=8)), agents.Policy)

    class Mine:
        def act(self, obs, info):
            return 0

    assert isinstance(Mine(), agents.Policy)


def test_evaluate_masked_random(env):
    res = agents.evaluate(agents.MaskedRandomPolicy(seed=0), env, episodes=12, seed=0)
    assert res.episodes == 12
    assert res.invalid_rate == 0.0  # it only takes valid actions
    assert res.success_rate + res.dead_end_rate == pytest.approx(1.0)
    assert 1 <= res.mean_steps <= 4
    assert sum(v["episodes"] for v in res.by_size.values()) == 12
    again = agents.evaluate(agents.MaskedRandomPolicy(seed=0), env, episodes=12, seed=0)
    assert again.success_rate == res.success_rate and again.mean_steps == res.mean_steps


def test_evaluate_expert_and_random_on_explicit_assemblies(env):
    asms = toy_assemblies()
    expert = agents.evaluate(experts.ExpertPolicy(env, seed=0), env, assemblies=asms)
    feasible = [experts.solve_table(env.unwrapped.validity_table(a)).feasible for a in asms]
    assert expert.episodes == len(asms)
    assert expert.success_rate == pytest.approx(np.mean(feasible))
    rnd = agents.evaluate(agents.RandomPolicy(seed=0), env, assemblies=asms)
    assert rnd.episodes == len(asms) and rnd.success_rate <= expert.success_rate


def test_evaluate_rejects_non_policies(env):
    with pytest.raises(TypeError):
        agents.evaluate(object(), env, episodes=1)


def test_bcpolicy_act_modes(env):
    torch.manual_seed(0)
    model = GraphAssemblyNetwork(hidden_channels=8)
    for mode in ("greedy", "plan"):
        pol = agents.BCPolicy(model, mode=mode, threshold=0.0)
        obs, info = env.reset(seed=3)
        pol.reset()
        n = info["num_parts"]
        a = pol.act(obs, info)
        assert 0 <= a < n
        if mode == "greedy":
            p = pol.probabilities(obs, [0])[0]
            assert a == int(np.argmax(p))
        else:
            assert a == pol.plan(obs, threshold=0.0, max_sequences=1)[0].sequence[0]
    masked = agents.BCPolicy(model, use_action_mask=True)
    res = agents.evaluate(masked, env, episodes=6, seed=0)
    assert res.invalid_rate == 0.0


def test_improved_policy_acts_from_workspace_observations():
    model = GraphAssemblyNetwork(variant="improved", hidden_channels=16)
    pol = agents.BCPolicy(model)
    env = gym.make("AssemblySeq-v0", max_parts=7, assemblies=toy_assemblies(), workspace_features=True)
    obs, info = env.reset(seed=1)
    a = pol.act(obs, info)
    assert a == int(np.argmax(pol.probabilities(env.unwrapped.assembly, [0])[0]))
    plain = gym.make("AssemblySeq-v0", max_parts=7, assemblies=toy_assemblies())
    obs, info = plain.reset(seed=1)
    with pytest.raises(ValueError, match="workspace_features=True"):
        pol.act(obs, info)
    env.close()
    plain.close()


def test_policy_with_validity_model_reads_the_assembly_from_info(env, toy_records):
    from agents.validity_model import ValidityModel

    torch.manual_seed(0)
    pol = agents.BCPolicy(GraphAssemblyNetwork(hidden_channels=8), validity=ValidityModel(hidden=8, layers=1),
                          mode="plan", head="min", threshold=0.0)
    obs, info = env.reset(seed=3)
    assert info["assembly"] is env.unwrapped.assembly
    a = pol.act(obs, info)
    assert a == pol.plan(info["assembly"], max_sequences=1)[0].sequence[0]
    res = agents.evaluate(pol, env, episodes=3, seed=0)
    assert res.episodes == 3
    with pytest.raises(ValueError, match="info\\['assembly'\\]"):
        pol.act(obs, {})
