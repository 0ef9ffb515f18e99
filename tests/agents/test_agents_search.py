"""Sequence search (Algorithm 1): semantics, ranking, threshold, caps, time budget, validation pruning, and
the planner :func:`agents.plan` over a scorer."""

import types

import numpy as np
import pytest
from toys import FunctionScorer, algorithm1, toy_probs

import agents.search
from agents import Pruned, TableMask, plan
from agents.search import SearchConfig, search_sequences
from agents.step_scores import HEAD_REGISTRY, HEADS


def search(f, n, **kw):
    threshold = kw.pop("threshold", 0.5)
    return search_sequences(f, n, threshold=threshold, config=SearchConfig(**kw))


@pytest.mark.parametrize("n,lam,seed,score", [(4, 0.3, 0, "min"), (5, 0.5, 1, "min"), (5, 0.2, 2, "product"),
                                              (6, 0.45, 3, "min"), (3, 0.99, 4, "min")])
def test_search_equals_algorithm1_ranked(n, lam, seed, score):
    f = toy_probs(n, seed)
    expected, visited = algorithm1(f, n, lam, score)
    res = search(f, n, threshold=lam, max_sequences=None, score=score, batch_states=3)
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
    # every state of the threshold-filtered tree is evaluated once (memoised), and no other
    assert res.states_evaluated == len(visited)


def test_max_sequences_keeps_the_top_ones():
    f = toy_probs(6, 7)
    full = search(f, 6, threshold=0.2, max_sequences=None)
    assert len(full) > 10
    top = search(f, 6, threshold=0.2, max_sequences=10)
    assert [p.score for p in top] == pytest.approx([p.score for p in full[:10]])
    assert top.stopped_by == "max_sequences" and not top.exhaustive


def test_time_budget_stops_the_search(monkeypatch):
    """The budget is measured on a fake clock that advances 1 s per evaluation (no dependence on the
    machine's speed): a 20 s budget allows exactly 21 evaluations (the check runs before each batch)."""
    clock = {"t": 1000.0, "calls": 0}
    monkeypatch.setattr(agents.search, "time", types.SimpleNamespace(perf_counter=lambda: clock["t"]))
    f = toy_probs(12, 0)

    def slow(states):
        clock["t"] += 1.0
        clock["calls"] += 1
        return f(states)

    res = search(slow, 12, threshold=0.05, time_budget_s=20.0, max_sequences=None, batch_states=8)
    assert clock["calls"] == 21
    assert res.stopped_by == "time_budget" and not res.exhaustive
    assert len(res) >= 1  # deepest-first diving completes a sequence within 12 evaluations
    assert res.best.sequence and sorted(res.best.sequence) == list(range(12))


def test_state_cap():
    f = toy_probs(12, 0)
    capped = search(f, 12, threshold=0.05, max_states=20, batch_states=8)
    assert capped.states_evaluated == 20 and capped.stopped_by == "max_states" and not capped.exhaustive


def test_first_plan_dives_before_widening():
    """Until a complete sequence exists, batches hold at most ``dive_states`` states: with 12 parts the
    first plan needs 12 levels, reached in exactly 12 small batches."""
    sizes = []
    f = toy_probs(12, 3)

    def spy(states):
        sizes.append(len(states))
        return f(states)

    res = search(spy, 12, threshold=0.01, max_states=200, batch_states=64, dive_states=2)
    assert len(res) >= 1
    assert sizes[:12] == [1] + [2] * 11 and max(sizes[12:]) == 64


def test_validate_prunes_invalid_actions(toy_records):
    for rec in toy_records:
        n = rec.num_parts
        scorer = Pruned(FunctionScorer(toy_probs(n, 5), n), TableMask(rec.table))
        res = plan(scorer, rec.assembly, SearchConfig(threshold=0.0, max_sequences=None))
        assert {p.sequence for p in res} == set(rec.solution.sequences())
        assert all(rec.table.is_valid_sequence(p.sequence) for p in res)
    with pytest.raises(ValueError, match="parts"):
        plan(Pruned(FunctionScorer(toy_probs(5, 0), 5), TableMask(toy_records[0].table)), None)


def test_plan_takes_the_scorers_default_threshold_and_falls_back():
    f = toy_probs(5, 1)
    for lam in (0.3, 0.6):
        expected, visited = algorithm1(f, 5, lam)
        res = plan(FunctionScorer(f, 5, default_threshold=lam), None, SearchConfig(max_sequences=None))
        assert {p.sequence: pytest.approx(p.score) for p in res} == expected
        assert res.states_evaluated == len(visited) and res.forward_passes >= 1
    cfg = SearchConfig(threshold=0.999, fallback_thresholds=(0.3,), max_sequences=None)
    res = plan(FunctionScorer(f, 5), None, cfg)  # nothing at 0.999, then Algorithm 1 at 0.3
    assert {p.sequence for p in res} == set(algorithm1(f, 5, 0.3)[0])


def test_plan_from_a_start_state_plans_the_unplaced_parts():
    """From a state with parts 1 and 3 placed, the plans are Algorithm 1 over the other parts (their own
    indices), with the probabilities of the full states."""
    n, start = 6, 0b001010
    f = toy_probs(n, 4)
    rest = [0, 2, 4, 5]

    def sub(states):
        full = [start | sum(1 << rest[j] for j in range(len(rest)) if (s >> j) & 1) for s in states]
        return f(full)[:, rest]

    expected, _ = algorithm1(sub, len(rest), 0.2)
    res = plan(FunctionScorer(f, n), None, SearchConfig(threshold=0.2, max_sequences=None), start=start)
    got = {p.sequence: p.score for p in res}
    assert got.keys() == {tuple(rest[j] for j in s) for s in expected}
    for s, v in expected.items():
        assert got[tuple(rest[j] for j in s)] == pytest.approx(v)


def test_plan_runs_with_its_torch_threads_and_restores_the_setting():
    import torch

    f, seen = toy_probs(4, 0), []

    def counting(states):
        seen.append(torch.get_num_threads())
        return f(states)

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        plan(FunctionScorer(counting, 4), None, SearchConfig(threshold=0.3))
        assert set(seen) == {1} and torch.get_num_threads() == 2  # one thread by default, then restored
        seen.clear()
        plan(FunctionScorer(counting, 4), None, SearchConfig(threshold=0.3, plan_threads=None))
        assert set(seen) == {2}  # None leaves torch's setting alone
    finally:
        torch.set_num_threads(before)
    with pytest.raises(ValueError, match="plan_threads"):
        SearchConfig(plan_threads=0)


def test_no_sequence_when_threshold_blocks():
    res = search(lambda s: np.zeros((len(s), 3)), 3, threshold=0.5)
    assert len(res) == 0 and res.best is None and res.exhaustive
    assert res.states_evaluated == 1  # only the initial state, whose every action is cut


def test_search_config_defaults_and_validation():
    cfg = SearchConfig()
    assert (cfg.head, cfg.threshold, cfg.max_sequences, cfg.score) == (None, None, 1000, "min")
    assert HEADS == ("network", "validity", "network_min_validity")
    assert {h: HEAD_REGISTRY[h].default_threshold for h in HEADS} == \
        {"network": 0.5, "validity": 0.5, "network_min_validity": 0.05}
    assert SearchConfig(fallback_thresholds=[0.3, 0.1]).fallback_thresholds == (0.3, 0.1)
    assert SearchConfig(**SearchConfig(head="validity", threshold=0.2).to_dict()) == \
        SearchConfig(head="validity", threshold=0.2)
    for bad in ({"head": "expert"}, {"score": "mean"}, {"threshold": 1.5}, {"fallback_thresholds": (2.0,)},
                {"max_sequences": 0}, {"batch_states": 0}, {"time_budget_s": 0.0}):
        with pytest.raises(ValueError):
            SearchConfig(**bad)
