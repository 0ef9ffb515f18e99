"""Step scorers as values: each implementation's probabilities, the privileged table mask, the combinations,
the head registry, and planning with a scorer (``agents.plan``)."""

import numpy as np
import pytest
import torch
from toys import FunctionScorer, toy_probs

from agents import (
    BCPolicy,
    MinScorer,
    NetworkScorer,
    PolicyScorer,
    Pruned,
    SearchConfig,
    StepScorer,
    TableMask,
    ValidityScorer,
    network_config,
    plan,
)
from agents.graph_data import AssemblyTensors, collate
from agents.model import GraphAssemblyNetwork
from agents.step_scores import HEAD_REGISTRY, HEADS, head_spec
from agents.validity_model import ValidityModel, ValidityModelConfig
from asp_gym.envs.assembly_seq import AssemblySeqEnv


class _Uniform:
    """A policy with uniform probabilities over the allowed parts."""

    def probabilities(self, obs, states, masks):
        return masks / np.maximum(masks.sum(1, keepdims=True), 1)


@pytest.fixture(scope="module")
def models():
    torch.manual_seed(0)
    net = GraphAssemblyNetwork(network_config("relational", hidden_channels=16))
    torch.manual_seed(1)
    return net, ValidityModel(ValidityModelConfig(hidden=16, layers=1))


def test_every_implementation_is_a_step_scorer(models, toy_records):
    net, vm = models
    table = toy_records[0].table
    scorers = [NetworkScorer(net), ValidityScorer(vm), MinScorer(NetworkScorer(net), ValidityScorer(vm)),
               TableMask(table), Pruned(NetworkScorer(net), TableMask(table)),
               PolicyScorer(_Uniform(), TableMask(table))]
    assert all(isinstance(s, StepScorer) for s in scorers)
    assert [s.privileged for s in scorers] == [False, False, False, True, True, True]
    assert [s.default_threshold for s in scorers] == [0.5, 0.5, 0.5, 0.5, 0.5, 0.0]


def test_the_scorers_probabilities(models, toy_records):
    net, vm = models
    rec = toy_records[3]
    a, states = rec.assembly, [0, 1, 2, 5]
    pn = NetworkScorer(net).for_assembly(a)(states)
    batch = collate([AssemblyTensors.from_assembly(a)], [0] * len(states), states, features=net.config.features)
    np.testing.assert_allclose(pn, net.predict_dense(batch)[:, : a.num_parts].numpy(), atol=1e-6)
    pv = ValidityScorer(vm).for_assembly(a)(states)
    np.testing.assert_allclose(pv, vm.valid_probabilities(a, states))
    np.testing.assert_allclose(MinScorer(NetworkScorer(net), ValidityScorer(vm)).for_assembly(a)(states),
                               np.minimum(pn, pv))
    valid = rec.table.valid_action_masks(np.array(states))
    np.testing.assert_array_equal(TableMask(rec.table).for_assembly(a)(states), valid.astype(float))
    np.testing.assert_array_equal(Pruned(NetworkScorer(net), TableMask(rec.table)).for_assembly(a)(states),
                                  np.where(valid, pn, -1.0))
    with pytest.raises(ValueError, match="needs the Assembly"):
        ValidityScorer(vm).for_assembly(AssemblyTensors.from_assembly(a))
    with pytest.raises(ValueError, match="the table has"):
        TableMask(toy_records[0].table).for_assembly(a)


def test_planning_with_the_table_mask_gives_every_valid_order(toy_records):
    """The privileged mask alone is an exact planner: every feasible order, each with score 1."""
    for rec in toy_records:
        res = plan(TableMask(rec.table), rec.assembly, SearchConfig(max_sequences=None))
        assert {p.sequence for p in res} == set(rec.solution.sequences())
        assert all(p.score == 1.0 for p in res) and res.forward_passes == 0


def test_the_table_mask_of_an_env_follows_its_episodes(toy_records):
    feasible = [r for r in toy_records if r.feasible]
    env = AssemblySeqEnv(assemblies=feasible)
    mask = TableMask.from_env(env)
    for rec in feasible[:3]:
        env.reset(options={"assembly": rec})  # the record: its (synthetic) table
        res = plan(mask, rec.assembly, SearchConfig(max_sequences=None))
        assert {p.sequence for p in res} == set(rec.solution.sequences())


def test_policy_scorer_passes_the_allowed_parts_as_masks(toy_records, models):
    rec = toy_records[2]
    env = AssemblySeqEnv(assemblies=[rec])
    obs, _ = env.reset(options={"assembly": rec})
    got = []

    class Spy(_Uniform):
        def probabilities(self, obs, states, masks):
            got.append(masks.copy())
            return super().probabilities(obs, states, masks)

    f = PolicyScorer(Spy(), TableMask(rec.table)).for_assembly(rec.assembly, obs)
    p = f([0, 1])
    n = rec.num_parts
    valid = rec.table.valid_action_masks(np.array([0, 1]))
    valid[~valid.any(1)] = True  # a state without an allowed part: every part
    np.testing.assert_array_equal(got[0][:, :n], valid)
    assert not got[0][:, n:].any() and p.shape == (2, n) and f.forward_passes == 1
    with pytest.raises(ValueError, match="observation"):
        PolicyScorer(Spy(), TableMask(rec.table)).for_assembly(rec.assembly)
    with pytest.raises(TypeError, match="probabilities"):
        PolicyScorer(object(), TableMask(rec.table))


def test_the_head_registry_builds_each_heads_scorer(models, toy_records):
    net, vm = models
    a, states = toy_records[3].assembly, [0, 3, 6]
    assert HEADS == tuple(HEAD_REGISTRY) == ("network", "validity", "network_min_validity")
    pol = BCPolicy(net, validity=vm)
    kinds = {"network": NetworkScorer, "validity": ValidityScorer, "network_min_validity": MinScorer}
    for name in HEADS:
        spec = head_spec(name)
        scorer = spec.build(net, vm)
        assert isinstance(scorer, kinds[name]) and scorer.default_threshold == spec.default_threshold
        np.testing.assert_allclose(scorer.for_assembly(a)(states), pol.probabilities(a, states, head=name))
        assert pol.with_search(head=name).threshold == spec.default_threshold
    assert [head_spec(h).needs_validity for h in HEADS] == [False, True, True]
    with pytest.raises(ValueError, match="needs a learned validity model"):
        head_spec("validity").build(net, None)
    for retired in ("expert", "valid", "min"):
        with pytest.raises(ValueError, match="is not one of"):
            head_spec(retired)


def test_bc_policy_plans_through_its_scorer(models, toy_records):
    net, vm = models
    rec = toy_records[3]
    pol = BCPolicy(net, validity=vm)
    for head in HEADS:
        cfg = SearchConfig(head=head, max_sequences=None)
        mine, direct = pol.plan(rec.assembly, cfg), plan(pol.scorer(head), rec.assembly, cfg)
        assert [(p.sequence, p.score) for p in mine] == [(p.sequence, p.score) for p in direct]
        pruned = pol.plan(rec.assembly, cfg, validate=rec.table)
        assert all(rec.table.is_valid_sequence(p.sequence) for p in pruned)
        assert [p.sequence for p in pruned] == \
            [p.sequence for p in plan(Pruned(pol.scorer(head), TableMask(rec.table)), rec.assembly, cfg)]


def test_plan_over_a_function_scorer_counts_its_evaluations():
    f = toy_probs(5, 2)
    res = plan(FunctionScorer(f, 5), None, SearchConfig(threshold=0.3, batch_states=4, max_sequences=None))
    assert res.forward_passes >= -(-res.states_evaluated // 4) and res.states_evaluated > 1
