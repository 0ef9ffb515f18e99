"""Metrics: the thesis's worked examples (Sec. 5.2.1) and agreement with scikit-learn."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from sklearn.metrics import average_precision_score, roc_auc_score

from agents import metrics as M


def test_step_precision_recall_worked_example():
    # Thesis 5.2.1: y = [1, 0, 1, 1, 0], y_pred = [0.99, 0, 0.3, 0.7, 0.55], threshold 0.5.
    prec, rec = M.precision_recall_at([1, 0, 1, 1, 0], [0.99, 0, 0.3, 0.7, 0.55], 0.5)
    assert prec == pytest.approx(2 / 3)
    assert rec == pytest.approx(2 / 3)


def test_precision_at_k_worked_example():
    # Thesis 5.2.1: P@3 with |REL| = 5, |RET| = 2, one of them correct -> k = min(3, 2) = 2 -> 1/2.
    rel = [(0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1)]
    ret = [((0, 1, 2), 0.9), ((2, 1, 0), 0.8)]
    assert M.precision_at_k(ret, rel, 3) == pytest.approx(0.5)


def test_precision_at_k_skipped_and_empty():
    rel = [(0, 1, 2)]
    assert M.precision_at_k([((0, 1, 2), 0.9)], rel, 2) is None  # |REL| < k
    assert M.precision_at_k([], rel, 1) == 0.0
    ranked = [((1, 0, 2), 0.95), ((0, 1, 2), 0.9)]
    assert M.precision_at_k(ranked, rel, 1) == 0.0  # top-1 is wrong


def test_sequence_score_ranking_in_p_at_k():
    rel = [(0, 1), (1, 0)]
    ret = [((1, 0), 0.2), ((9, 9), 0.95), ((0, 1), 0.9)]
    assert M.precision_at_k(ret, rel, 1) == 0.0
    assert M.precision_at_k(ret, rel, 2) == pytest.approx(0.5)


def test_ir_auc_perfect_and_empty():
    rel = [(0, 1, 2), (1, 0, 2)]
    assert M.ir_pr_auc([((0, 1, 2), 0.9), ((1, 0, 2), 0.8)], rel) == pytest.approx(1.0)
    assert M.ir_pr_auc([], rel) == 0.0
    assert M.ir_pr_auc([((0, 1, 2), 0.9)], []) is None
    # half the relevant set retrieved, perfectly ranked: AUC 1/2
    assert M.ir_pr_auc([((0, 1, 2), 0.9)], rel) == pytest.approx(0.5)


items_strategy = st.lists(st.tuples(st.booleans(), st.integers(0, 20)), min_size=1, max_size=30)


@settings(max_examples=60, deadline=None)
@given(items_strategy, st.integers(0, 5))
def test_ir_auc_matches_sklearn_average_precision(items, missing):
    # retrieved sequences: i-th with a quantised score (ties happen); relevant ones flagged.
    assume(any(r for r, _ in items))  # sklearn's AP needs a positive; the other cases are tested below
    ret = [((i,), s / 20) for i, (_, s) in enumerate(items)]
    rel = [(i,) for i, (r, _) in enumerate(items) if r]
    rel_all = rel + [(1000 + j,) for j in range(missing)]  # relevant but never retrieved
    y = np.array([r for r, _ in items])
    s = np.array([x / 20 for _, x in items])
    expected = average_precision_score(y, s) * len(rel) / len(rel_all)
    assert M.ir_pr_auc(ret, rel_all) == pytest.approx(expected, abs=1e-12)


@settings(max_examples=30, deadline=None)
@given(items_strategy, st.integers(1, 5))
def test_ir_auc_without_relevant_retrievals(items, missing):
    ret = [((i,), s / 20) for i, (_, s) in enumerate(items)]
    missed = [(1000 + j,) for j in range(missing)]
    # nothing relevant exists: undefined; relevant sequences exist but none was retrieved: 0
    assert M.ir_pr_auc(ret, []) is None
    assert M.ir_pr_auc(ret, missed) == 0.0


def test_ir_curve_values():
    rel = [(0,), (1,), (2,)]
    ret = [((0,), 0.9), ((5,), 0.8), ((1,), 0.7)]
    prec, rec, thr = M.ir_precision_recall_curve(ret, rel)
    np.testing.assert_allclose(prec, [1.0, 0.5, 2 / 3])
    np.testing.assert_allclose(rec, [1 / 3, 1 / 3, 2 / 3])
    np.testing.assert_allclose(thr, [0.9, 0.8, 0.7])


def test_step_auc_matches_sklearn_and_macro():
    rng = np.random.default_rng(0)
    y = rng.integers(0, 2, 200)
    p = np.clip(y * 0.3 + rng.random(200) * 0.7, 0, 1)
    sizes = np.repeat([3, 5], 100)
    assert M.step_pr_auc(y, p) == pytest.approx(average_precision_score(y, p))
    per, macro = M.step_pr_auc_by_size(sizes, y, p)
    a3 = average_precision_score(y[:100], p[:100])
    a5 = average_precision_score(y[100:], p[100:])
    assert per[3] == pytest.approx(a3) and per[5] == pytest.approx(a5)
    assert macro == pytest.approx((a3 + a5) / 2)
    assert np.isnan(M.step_pr_auc([0, 0], [0.1, 0.2]))


def test_roc_auc_matches_sklearn():
    y = [1, 0, 1, 1, 0, 0]
    s = [0.9, 0.3, 0.4, 0.8, 0.5, 0.1]
    assert M.roc_auc(y, s) == pytest.approx(roc_auc_score(y, s))
    assert np.isnan(M.roc_auc([1, 1], [0.2, 0.3]))


def test_roc_auc_per_kind_worked_example():
    # feasible 0.9, 0.6; kind a: 0.1, 0.2 (all below); kind b: 0.7, 0.5 -> 3 of the 4 (feasible, b) pairs are ranked right
    s = [0.9, 0.1, 0.7, 0.6, 0.2, 0.5]
    y = [1, 0, 0, 1, 0, 0]
    kinds = ["feasible", "a", "b", "feasible", "a", "b"]
    assert M.roc_auc_per_kind(s, y, kinds) == {"a": 1.0, "b": 0.75}
    assert list(M.roc_auc_per_kind(s, y, kinds)) == ["a", "b"]  # sorted, "feasible" left out
    assert np.isnan(M.roc_auc_per_kind([0.1, 0.2], [0, 0], ["a", "a"])["a"])  # no feasible items


def test_aggregate_by_size():
    a = M.sequence_metrics(3, [((0, 1, 2), 0.9), ((2, 1, 0), 0.4)], [(0, 1, 2)], ks=(1, 2))
    b = M.sequence_metrics(3, [((1, 0, 2), 0.9)], [(0, 1, 2), (1, 0, 2)], ks=(1, 2))
    rep = M.aggregate_by_size([a, b])[3]
    assert rep.num_assemblies == 2
    assert rep.seq_auc == pytest.approx((1.0 + 0.5) / 2)
    assert rep.p_at_k[1] == pytest.approx(1.0)
    assert rep.p_at_k[2] == pytest.approx(1.0) and rep.p_at_k_count[2] == 1
    assert rep.top1_hit_rate == 1.0


def test_validity_table_errors_of_a_hand_built_pair():
    from asp_gym.core import ValidityTable

    def table(reachable, blocked_by):
        return ValidityTable(np.array(reachable, bool), np.array(blocked_by, np.int64), np.array([0b10, 0b01]),
                             np.array([True, True]))

    truth = table([[True], [True]], [[0b10], [0]])  # part 0's one grasp is blocked once part 1 is placed
    pred = table([[True, True], [True, False]], [[0, 0], [0, 0]])  # an extra reachable slot, no blocking
    # facts: 4 reachability slots (the extra reachable one wrong) + 2 blocking facts (part 1 blocking part 0 missed)
    # states: 4 states x 2 parts, wrong only for part 0 once part 1 is placed (predicted valid)
    assert M.validity_table_errors([(pred, truth)]) == {"fact_error": 2 / 6, "state_error": 1 / 8}
    assert M.validity_table_errors([(truth, truth)] * 3) == {"fact_error": 0.0, "state_error": 0.0}
    assert M.validity_table_errors([(pred, truth)], max_state_parts=1) == {"fact_error": 2 / 6, "state_error": 0.0}
    assert M.validity_table_errors([]) == {"fact_error": 0.0, "state_error": 0.0}
