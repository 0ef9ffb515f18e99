"""Evaluation: the policy protocol and baselines acting in the real env (``evaluate``), and planners scored
against the expert (``evaluate_records``) with oracle policies whose answers are known."""

import itertools
import json
import math

import gymnasium as gym
import numpy as np
import pytest
from toys import FunctionScorer, toy_assemblies

import agents
import asp_gym  # noqa: F401  (registers AssemblySeq-v0)
import experts
from agents import SearchConfig, network_config, plan
from agents.evaluation import evaluate_records, replay_sequence
from agents.model import GraphAssemblyNetwork


class StepCounter(gym.Wrapper):
    def __init__(self, env):
        super().__init__(env)
        self.steps = 0

    def step(self, action):
        self.steps += 1
        return self.env.step(action)


@pytest.fixture(scope="module")
def env():
    e = gym.make("AssemblySeq-v0", max_parts=7, assemblies=toy_assemblies())
    yield e
    e.close()


# --------------------------------------------------------------------------------------- env episodes
def test_protocol_membership():
    assert isinstance(agents.RandomPolicy(0), agents.Policy)
    assert isinstance(agents.MaskedRandomPolicy(0), agents.Policy)
    assert isinstance(agents.BCPolicy(GraphAssemblyNetwork(network_config("thesis", hidden_channels=8))),
                      agents.Policy)

    class Mine:
        def act(self, obs, info):
            return 0

    assert isinstance(Mine(), agents.Policy)
    assert not isinstance(object(), agents.Policy)


def test_evaluate_masked_random(env):
    counted = StepCounter(env)
    res = agents.evaluate(agents.MaskedRandomPolicy(seed=0), counted, episodes=12, seed=0)
    assert res.episodes == 12
    assert res.invalid_rate == 0.0  # it only takes valid actions
    assert res.success_rate + res.dead_end_rate == pytest.approx(1.0)
    assert res.mean_steps == pytest.approx(counted.steps / 12)
    assert sum(v["episodes"] for v in res.by_size.values()) == 12
    assert sum(res.failures.values()) == round(12 * (1 - res.success_rate))
    again = agents.evaluate(agents.MaskedRandomPolicy(seed=0), env, episodes=12, seed=0)
    assert again.success_rate == res.success_rate and again.mean_steps == res.mean_steps
    assert "12 episodes" in res.summary()


def test_evaluate_expert_and_random_on_explicit_assemblies(env):
    asms = toy_assemblies()
    tables = [env.unwrapped.validity_table(a) for a in asms]
    feasible = [experts.solve_table(t).feasible for t in tables]
    expert = agents.evaluate(experts.ExpertPolicy(env, seed=0), env, assemblies=asms)
    assert expert.episodes == len(asms)
    assert expert.success_rate == pytest.approx(np.mean(feasible)) and expert.invalid_rate == 0.0
    for a, f in zip(asms, feasible, strict=True):  # one by one: success exactly on the feasible ones
        one = agents.evaluate(experts.ExpertPolicy(env, seed=0), env, assemblies=[a])
        assert one.success_rate == float(f)
        if f:
            assert one.mean_steps == a.num_parts
    rnd = agents.evaluate(agents.RandomPolicy(seed=0), env, episodes=20, seed=0)
    assert rnd.episodes == 20 and rnd.invalid_rate > 0.0  # it ignores validity
    assert rnd.success_rate + rnd.dead_end_rate + rnd.invalid_rate == pytest.approx(1.0)


def test_evaluate_rejects_non_policies(env):
    with pytest.raises(TypeError, match="act"):
        agents.evaluate(object(), env, episodes=1)


def test_replay_sequence(env, toy_records):
    rec = toy_records[2]
    table = env.unwrapped.validity_table(rec.assembly)
    good = next(iter(experts.solve_table(table).sequences()))
    assert replay_sequence(env, rec.assembly, good) == (True, None)
    bad = next(p for p in itertools.permutations(range(rec.num_parts)) if not table.is_valid_sequence(p))
    ok, why = replay_sequence(env, rec.assembly, bad)
    assert ok is False and isinstance(why, str)


# -------------------------------------------------------------------------- planners against the expert
class TableScorer:
    """A StepScorer whose probabilities come from the record itself: 1 for expert actions
    (``kind="oracle"``) or for every unplaced part (``kind="eager"``), 0 otherwise."""

    privileged = True  # it reads the records' labels
    default_threshold = 0.5

    def __init__(self, records, kind: str):
        self.by_assembly = {r.assembly: r for r in records if r.feasible}
        self.kind = kind

    def probabilities(self, assembly, states):
        rec = self.by_assembly[assembly]
        n = rec.num_parts
        out = np.zeros((len(states), n))
        for row, s in enumerate(states):
            mask = int(rec.solution.expert_action_mask(int(s))) if self.kind == "oracle" else ~int(s)
            out[row] = [(mask >> i) & 1 for i in range(n)]
        return out

    def for_assembly(self, assembly, obs=None):
        n = self.by_assembly[assembly].num_parts
        return FunctionScorer(lambda st: self.probabilities(assembly, st), n).for_assembly(assembly)


def test_oracle_policy_scores_perfectly(toy_records):
    rep = evaluate_records(TableScorer(toy_records, "oracle"), toy_records)
    assert rep.replay_success == 1.0
    assert set(rep.by_size) == {r.num_parts for r in toy_records if r.feasible}
    assert sum(d["num_assemblies"] for d in rep.by_size.values()) == sum(r.feasible for r in toy_records)
    for d in rep.by_size.values():
        assert d["seq_auc"] == pytest.approx(1.0) and d["step_auc"] == pytest.approx(1.0)
        assert d["missed_expert_rate"] == 0.0 and d["no_sequence_rate"] == 0.0
        assert d["p_at_k"][1] == pytest.approx(1.0) and d["top1_hit_rate"] == 1.0
        assert d["mean_retrieved"] == d["mean_relevant"]
        assert np.isnan(d["dead_end_pass_rate"]) or d["dead_end_pass_rate"] == 0.0
        assert np.isnan(d["invalid_pass_rate"]) or d["invalid_pass_rate"] == 0.0
    assert rep.seq_auc_macro == pytest.approx(1.0) and rep.step_auc_macro == pytest.approx(1.0)
    assert rep.to_dict()["replay_success"] == 1.0


def test_eager_policy_passes_every_wrong_action(toy_records):
    rep = evaluate_records(TableScorer(toy_records, "eager"), toy_records)
    rates = [d["invalid_pass_rate"] for d in rep.by_size.values()]
    assert all(d["missed_expert_rate"] == 0.0 for d in rep.by_size.values())
    assert any(r == 1.0 for r in rates) and all(np.isnan(r) or r == 1.0 for r in rates)
    # every order is retrieved, each with score 1
    for n, d in rep.by_size.items():
        assert d["mean_retrieved"] == math.factorial(n)
    # pruning with the table leaves exactly the feasible orders, each replaying to success
    val = evaluate_records(TableScorer(toy_records, "eager"), toy_records, validate=True)
    assert val.replay_success == 1.0
    assert all(d["seq_auc"] == pytest.approx(1.0) for d in val.by_size.values())
    assert all(d["mean_retrieved"] == d["mean_relevant"] for d in val.by_size.values())


def test_evaluate_records_replays_the_top_plan_through_the_env(toy_records):
    """``replay="env"`` steps each record's top-ranked plan through AssemblySeq-v0 (MuJoCo's validity, not
    the record's table: the toy tables are synthetic, so the two disagree on some plans)."""
    pol = TableScorer(toy_records, "eager")
    cfg = SearchConfig(threshold=0.5, max_sequences=None)
    env = gym.make("AssemblySeq-v0", max_parts=7)
    feasible = [r for r in toy_records if r.feasible]
    by_env = [replay_sequence(env, r.assembly, plan(pol, r.assembly, cfg)[0].sequence)[0] for r in feasible]
    by_table = [r.table.is_valid_sequence(plan(pol, r.assembly, cfg)[0].sequence) for r in feasible]
    assert by_env != by_table  # so the two replays are told apart
    rep = evaluate_records(pol, toy_records, replay="env", env=env, search=cfg, step_metrics=False)
    assert rep.replay_success == pytest.approx(np.mean(by_env))
    assert evaluate_records(pol, toy_records, search=cfg, step_metrics=False).replay_success == \
        pytest.approx(np.mean(by_table))
    assert all(np.isnan(d["step_auc"]) and "missed_expert_rate" not in d for d in rep.by_size.values())
    assert evaluate_records(pol, toy_records, replay=None, step_metrics=False).replay_success is None
    env.close()


# ------------------------------------------------------------------------------------------- the robot
def test_evaluate_records_replays_with_the_policys_robot(offset_policy, offset_dataset):
    """Plans pruned with the (offset) tables are valid for the offset robot: replayed through the env they
    must all succeed, as they do through the tables."""
    feasible = offset_dataset.feasible_only()
    s = SearchConfig(head="validity", threshold=0.0, max_sequences=1)
    table = evaluate_records(offset_policy, feasible, search=s, replay="table", validate=True, step_metrics=False)
    assert table.replay_success == 1.0
    in_env = evaluate_records(offset_policy, feasible, search=s, replay="env", validate=True, step_metrics=False)
    assert in_env.replay_success == 1.0  # measured 25/27 on the default robot's env


def test_step_errors_count_each_kind_of_action():
    from agents.evaluation import StepErrors

    e = StepErrors()
    t, f = True, False
    e.add(np.array([[t, f], [f, f]]), np.array([[f, t], [f, f]]), np.array([[f, f], [t, t]]),
          passed=np.array([[f, t], [t, f]]))
    assert (e.expert, e.missed, e.dead_end, e.dead_end_passed, e.invalid, e.invalid_passed) == (1, 1, 1, 1, 2, 1)
    assert e.rates() == {"missed_expert_rate": 1.0, "dead_end_pass_rate": 1.0, "invalid_pass_rate": 0.5}
    assert all(np.isnan(v) for v in StepErrors().rates().values())


def test_a_policy_and_its_scorer_give_the_same_report(toy_records):
    """evaluate_records plans a BCPolicy through its head's scorer: with the network head, the report of the
    policy and of its scorer are the same (the step AUC is the network's in both)."""
    pol = agents.BCPolicy(GraphAssemblyNetwork(network_config("thesis", hidden_channels=8)))
    cfg = SearchConfig(threshold=0.3, max_sequences=None)
    by_policy = evaluate_records(pol, toy_records, search=cfg).to_dict()
    by_scorer = evaluate_records(pol.scorer(), toy_records, search=cfg).to_dict()
    for d in (by_policy, by_scorer):
        for v in d["by_size"].values():
            del v["plan_ms_median"], v["plan_ms_p90"]
        del d["seconds"]
    assert json.dumps(by_policy, sort_keys=True) == json.dumps(by_scorer, sort_keys=True)  # NaN-safe
