"""Acting with search: any policy's per-part probabilities order the planner's depth-first search."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from toys import make_record, synthetic_table, toy_assemblies

import agents
from agents import PolicyScorer, SearchAgent, TableMask, ValidityScorer
from agents.search_agent import DEFAULT_AGENT_SEARCH
from asp_gym.envs.assembly_seq import AssemblySeqEnv

UNTIMED = dataclasses.replace(DEFAULT_AGENT_SEARCH, time_budget_s=None)  # no wall-clock dependence in tests


class Preference:
    """A policy with fixed per-part preferences (the same in every state) and a greedy act."""

    def __init__(self, weights) -> None:
        self.w = np.asarray(weights, dtype=float)

    def probabilities(self, obs, states, masks):
        n = len(obs["part_mask"])
        p = np.zeros((len(states), n))
        p[:, : len(self.w)] = self.w / self.w.sum()
        return p

    def act(self, obs, info):
        return int(np.flatnonzero(info["action_mask"])[0])


@pytest.fixture(scope="module")
def feasible():
    out = []
    for i, a in enumerate(toy_assemblies()):
        for seed in range(200):
            rec = make_record(a, synthetic_table(a, 500 + 100 * i + seed))
            if rec.feasible and rec.num_sequences > 1:
                out.append(rec)
                break
    return out


def _best_by_min_score(rec, w):
    """Brute force: the complete valid order with the largest min step probability (ties: any)."""
    p = np.asarray(w, float) / np.sum(w)
    seqs = list(rec.solution.sequences())
    best = max(min(p[list(s)]) for s in seqs)
    return {tuple(s) for s in seqs if min(p[list(s)]) == best}


def test_the_plan_is_the_best_valid_order_under_the_policy(feasible):
    search = UNTIMED
    for k, rec in enumerate(feasible):
        w = np.random.default_rng(k).random(rec.num_parts) + 0.05
        env = AssemblySeqEnv(assemblies=[rec])
        agent = SearchAgent(Preference(w), TableMask.from_env(env), search=search)
        stats = agents.evaluate(agent, env, assemblies=[rec])
        assert stats.success_rate == 1.0  # the plan is valid: it is replayed through the env
        assert agent.last_plan.stopped_by in (None, "max_sequences")  # the whole tree was searched
        assert tuple(agent._plan) in _best_by_min_score(rec, w)


def test_search_completes_every_feasible_assembly_under_bad_preferences(feasible):
    """Preferences that lead greedy into dead ends on some toy (checked) only reorder the search."""
    greedy_ok, search_ok = [], []
    for rec in feasible:
        env = AssemblySeqEnv(assemblies=[rec])
        for w in (np.arange(rec.num_parts, 0, -1.0), np.arange(1.0, rec.num_parts + 1)):
            class Greedy(Preference):
                def act(self, obs, info):
                    valid = np.flatnonzero(info["action_mask"])
                    return int(valid[np.argmax(self.w[valid])]) if len(valid) else 0

            greedy_ok.append(agents.evaluate(Greedy(w), env, assemblies=[rec]).success_rate)
            search_ok.append(agents.evaluate(SearchAgent(Greedy(w), TableMask.from_env(env), search=UNTIMED), env, assemblies=[rec]).success_rate)
    assert min(greedy_ok) == 0.0  # greedy dead-ends somewhere
    assert min(search_ok) == 1.0


def test_with_a_bc_policy_and_the_learned_validity_model(heldout_validity):
    model, train, test = heldout_validity
    bc = agents.train_bc(train.feasible_only(), network=agents.network_config("relational", hidden_channels=16),
                         validity=False, train=agents.TrainConfig(epochs=1, progress=False))
    env = AssemblySeqEnv(assemblies=test.feasible_only())
    by_table = agents.evaluate(SearchAgent(bc, TableMask.from_env(env), search=UNTIMED), env,
                               assemblies=test.feasible_only())
    assert by_table.success_rate == 1.0  # the env's own table: every feasible assembly is completed
    learned = SearchAgent(bc, ValidityScorer(model), search=UNTIMED)
    stats = agents.evaluate(learned, env, assemblies=test.feasible_only())
    assert stats.success_rate >= 0.75 and learned.planned_episodes == stats.episodes


def test_a_plan_from_mid_episode_holds_the_unplaced_parts(feasible):
    """An agent that first acts after some parts are placed plans the rest (the parts' own indices) and
    completes the episode."""
    for k, rec in enumerate(feasible):
        env = AssemblySeqEnv(assemblies=[rec])
        first = next(iter(rec.solution.sequences()))[0]
        obs, info = env.reset(options={"assembly": rec})  # the record: its (synthetic) table
        obs, _, _, _, info = env.step(first)
        agent = SearchAgent(Preference(np.random.default_rng(k).random(rec.num_parts) + 0.05),
                            TableMask.from_env(env), search=UNTIMED)
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(agent.act(obs, info))
            done = term or trunc
        assert info["is_success"]
        assert sorted(agent.last_plan[0].sequence) == sorted(set(range(rec.num_parts)) - {first})


def test_the_ordering_comes_from_a_scorer(feasible):
    """A policy with probabilities(obs, states, masks) orders through PolicyScorer, which passes it the
    allowed parts as masks; an explicit ``order`` scorer gives the same plan."""
    rec = feasible[0]
    env = AssemblySeqEnv(assemblies=[rec])
    seen = []

    class Spy(Preference):
        def probabilities(self, obs, states, masks):
            seen.append((list(states), masks[:, : rec.num_parts].copy()))
            return super().probabilities(obs, states, masks)

    w = np.arange(1.0, rec.num_parts + 1)
    agent = SearchAgent(Spy(w), TableMask.from_env(env), search=UNTIMED)
    agents.evaluate(agent, env, assemblies=[rec])
    for states, masks in seen:
        np.testing.assert_array_equal(masks, rec.table.valid_action_masks(np.array(states)) |
                                      ~rec.table.valid_action_masks(np.array(states)).any(1, keepdims=True))
    mask = TableMask.from_env(env)
    explicit = SearchAgent(Preference(w), mask, search=UNTIMED, order=PolicyScorer(Preference(w), mask))
    agents.evaluate(explicit, env, assemblies=[rec])
    assert explicit.last_plan[0].sequence == agent.last_plan[0].sequence
    assert agents.rl.SearchAgent is agents.SearchAgent


def test_errors():
    with pytest.raises(TypeError, match="must be a StepScorer"):
        SearchAgent(Preference([1, 1]), "table")
    with pytest.raises(TypeError, match="probabilities"):
        SearchAgent(object(), TableMask.from_env(AssemblySeqEnv()))
    with pytest.raises(ValueError, match="reset it first"):
        TableMask.from_env(AssemblySeqEnv()).for_assembly(None)


def test_with_search_takes_a_config_and_changes_by_the_one_rule():
    agent = SearchAgent(Preference([1, 1]), TableMask.from_env(AssemblySeqEnv()))
    quick = agent.with_search(time_budget_s=0.01)
    assert quick.search == dataclasses.replace(agent.search, time_budget_s=0.01) and quick.order is agent.order
    assert agent.with_search(agents.SearchConfig(max_sequences=2)).search.threshold == 0.0  # None -> 0 for agents
    with pytest.raises(ValueError, match=r"^SearchAgent.with_search: unknown option 'budget' \(did you mean "
                                         r"'time_budget_s'\?\); the options are the fields of SearchConfig: head, "):
        agent.with_search(budget=0.01)
