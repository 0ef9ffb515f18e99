"""evaluate_records with oracle policies whose answers are known (synthetic tables, no network)."""

import numpy as np
import pytest

from agents.evaluation import evaluate_records
from agents.planner import PlanResult, search_sequences


class TablePolicy:
    """Probabilities from the record itself: 1 for expert actions (``kind="oracle"``) or for every unplaced
    part (``kind="eager"``), 0 otherwise."""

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

    def plan(self, assembly, threshold=0.5, validate=None, **_):
        n = self.by_assembly[assembly].num_parts
        res = search_sequences(lambda st: self.probabilities(assembly, st), n, threshold=threshold,
                               max_sequences=None, validate=validate)
        assert isinstance(res, PlanResult)
        return res


def test_oracle_policy_scores_perfectly(toy_records):
    rep = evaluate_records(TablePolicy(toy_records, "oracle"), toy_records)
    assert rep.replay_success == 1.0
    for d in rep.by_size.values():
        assert d["seq_auc"] == pytest.approx(1.0) and d["step_auc"] == pytest.approx(1.0)
        assert d["missed_expert_rate"] == 0.0 and d["no_sequence_rate"] == 0.0
        assert np.isnan(d["dead_end_pass_rate"]) or d["dead_end_pass_rate"] == 0.0
        assert np.isnan(d["invalid_pass_rate"]) or d["invalid_pass_rate"] == 0.0


def test_eager_policy_passes_every_wrong_action(toy_records):
    rep = evaluate_records(TablePolicy(toy_records, "eager"), toy_records)
    rates = [d["invalid_pass_rate"] for d in rep.by_size.values()]
    assert all(d["missed_expert_rate"] == 0.0 for d in rep.by_size.values())
    assert any(r == 1.0 for r in rates) and all(np.isnan(r) or r == 1.0 for r in rates)
    # every order is retrieved with the same score: precision = feasible share of all N! orders
    assert all(d["mean_retrieved"] >= d["mean_relevant"] for d in rep.by_size.values())
    # pruning with the table leaves exactly the feasible orders, each replaying to success
    val = evaluate_records(TablePolicy(toy_records, "eager"), toy_records, validate=True)
    assert val.replay_success == 1.0
    assert all(d["seq_auc"] == pytest.approx(1.0) for d in val.by_size.values())
