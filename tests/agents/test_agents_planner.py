"""Planner: Algorithm 1 semantics, ranking, threshold, caps, time budget, validation pruning."""

import time

import numpy as np
import pytest
import torch

import agents
from agents.model import GraphAssemblyNetwork
from agents.planner import BCPolicy, search_sequences


def toy_probs(n: int, seed: int):
    """A deterministic 'network': probabilities per (state, part) from a seeded hash."""
    def probs(states):
        out = np.zeros((len(states), n))
        for k, s in enumerate(states):
            out[k] = np.random.default_rng([seed, s]).random(n)
        return out
    return probs


def algorithm1(probs, n, lam, score="min"):
    """The thesis's TRAVERSE-TREE (recursive DFS over the state tree), placed parts skipped."""
    out = []

    def rec(state, seq, ps):
        if state == (1 << n) - 1:
            out.append((tuple(seq), ps))
            return
        y = probs([state])[0]
        for i in range(n):
            if (state >> i) & 1 or y[i] < lam:
                continue
            rec(state | (1 << i), seq + [i], ps + [y[i]])

    rec(0, [], [])
    agg = min if score == "min" else np.prod
    return {s: float(agg(p)) for s, p in out}


@pytest.mark.parametrize("n,lam,seed,score", [(4, 0.3, 0, "min"), (5, 0.5, 1, "min"), (5, 0.2, 2, "product"),
                                              (6, 0.45, 3, "min"), (3, 0.99, 4, "min")])
def test_search_equals_algorithm1_ranked(n, lam, seed, score):
    f = toy_probs(n, seed)
    expected = algorithm1(f, n, lam, score)
    res = search_sequences(f, n, threshold=lam, max_sequences=None, score=score, batch_states=3)
    got = {p.sequence: p.score for p in res}
    assert got.keys() == expected.keys()
    for s, v in expected.items():
        assert got[s] == pytest.approx(v)
    scores = [p.score for p in res]
    assert scores == sorted(scores, reverse=True)
    for p in res:
        assert min(p.step_probs) >= lam and sorted(p.sequence) == list(range(n))
        agg = min(p.step_probs) if score == "min" else float(np.prod(p.step_probs))
        assert p.score == pytest.approx(agg)
    assert res.exhaustive and res.stopped_by is None
    assert res.states_evaluated <= 2 ** n - 1


def test_max_sequences_keeps_the_top_ones():
    f = toy_probs(6, 7)
    full = search_sequences(f, 6, threshold=0.2, max_sequences=None)
    assert len(full) > 10
    top = search_sequences(f, 6, threshold=0.2, max_sequences=10)
    assert [p.score for p in top] == pytest.approx([p.score for p in full[:10]])
    assert top.stopped_by == "max_sequences" and not top.exhaustive


def test_time_budget_and_state_cap():
    f = toy_probs(12, 0)

    def slow(states):
        time.sleep(0.01)
        return f(states)

    t0 = time.perf_counter()
    res = search_sequences(slow, 12, threshold=0.05, time_budget=0.15, max_sequences=None, batch_states=8)
    assert time.perf_counter() - t0 < 3.0  # stopped by the budget (a loose bound: machines may be loaded)
    assert res.stopped_by == "time_budget" and not res.exhaustive
    assert len(res) >= 1  # deepest-first search completes a sequence early
    capped = search_sequences(f, 12, threshold=0.05, max_states=20, batch_states=8)
    assert capped.states_evaluated <= 20 and capped.stopped_by == "max_states"


def test_validate_prunes_invalid_actions(toy_records):
    rec = toy_records[2]
    n = rec.num_parts
    f = toy_probs(n, 5)
    res = search_sequences(f, n, threshold=0.0, max_sequences=None, validate=rec.table)
    assert {p.sequence for p in res} == set(rec.solution.sequences())


def test_no_sequence_when_threshold_blocks():
    res = search_sequences(lambda s: np.zeros((len(s), 3)), 3, threshold=0.5)
    assert len(res) == 0 and res.best is None


def test_bcpolicy_plan_matches_algorithm1(toy_records):
    torch.manual_seed(0)
    pol = BCPolicy(GraphAssemblyNetwork(hidden_channels=16, variant="improved"))
    a = toy_records[3].assembly
    n = a.num_parts

    def probs(states):
        return pol.probabilities(a, states)

    lam = float(np.median(pol.probabilities(a, [0])))
    expected = algorithm1(probs, n, lam)
    res = pol.plan(a, threshold=lam, max_sequences=None)
    assert {p.sequence for p in res} == set(expected)
    for p in res:
        assert p.score == pytest.approx(expected[p.sequence], abs=1e-6)
    assert res.forward_passes <= 2 * n  # a few small dive batches, then whole levels


def test_plan_accepts_graph_sources(toy_records):
    from asp_gym import AssemblyGraph

    pol = BCPolicy(GraphAssemblyNetwork(hidden_channels=8))
    a = toy_records[0].assembly
    r1 = pol.plan(a, threshold=0.0)
    r2 = pol.plan(AssemblyGraph.from_assembly(a), threshold=0.0)
    r3 = pol.plan(agents.AssemblyTensors.from_assembly(a), threshold=0.0)
    assert [p.sequence for p in r1] == [p.sequence for p in r2] == [p.sequence for p in r3]
    assert len(r1) == 6  # threshold 0: all 3! orders


def test_fallback_thresholds_reuse_evaluations(toy_records):
    torch.manual_seed(0)
    pol = BCPolicy(GraphAssemblyNetwork(hidden_channels=8))
    a = toy_records[2].assembly
    assert len(pol.plan(a, threshold=1.01)) == 0
    res = pol.plan(a, threshold=1.01, fallback_thresholds=(0.0,))
    assert len(res) == 24  # threshold 0: all 4! orders
    assert res.states_evaluated <= 2 ** 4 - 1


def test_heads_choose_the_step_probability(tmp_path, toy_records):
    from agents.validity_model import ValidityModel

    torch.manual_seed(0)
    net = GraphAssemblyNetwork(hidden_channels=16, variant="improved")
    vm = ValidityModel(hidden=16, layers=1)
    a = toy_records[3].assembly
    n = a.num_parts
    states = [0, 1, 2, 5]
    pe = BCPolicy(net).probabilities(a, states)
    pv = BCPolicy(net, validity=vm, head="valid").probabilities(a, states)
    pm = BCPolicy(net, validity=vm, head="min").probabilities(a, states)
    assert BCPolicy(net).head == "expert" and BCPolicy(net).threshold == 0.5
    assert BCPolicy(net, validity=vm).head == "valid" and BCPolicy(net, validity=vm).threshold == 0.5
    assert BCPolicy(net, validity=vm, head="min").threshold == 0.05
    np.testing.assert_allclose(pv, vm.valid_probabilities(a, states))
    np.testing.assert_allclose(pm, np.minimum(pe, pv), atol=1e-7)
    np.testing.assert_allclose(BCPolicy(net, validity=vm).probabilities(a, states, head="expert"), pe)
    for head in ("expert", "valid", "min"):
        pol = BCPolicy(net, validity=vm, head=head)

        def probs(st, pol=pol):
            return pol.probabilities(a, st)

        lam = float(np.median(probs([0])[0]))
        assert {q.sequence for q in pol.plan(a, threshold=lam, max_sequences=None)} == set(algorithm1(probs, n, lam))
    pol = BCPolicy(net, validity=vm, head="valid")
    pol.save(tmp_path / "m.pt")
    back = BCPolicy.load(tmp_path / "m.pt")
    assert back.head == "valid" and back.validity is not None
    np.testing.assert_allclose(back.probabilities(a, states), pv)
    with pytest.raises(ValueError, match="validity model"):
        BCPolicy(net, head="valid")
    with pytest.raises(ValueError, match="is not one of"):
        BCPolicy(net, validity=vm, head="both")
    with pytest.raises(ValueError, match="needs the Assembly"):
        pol.plan(agents.AssemblyTensors.from_assembly(a))
