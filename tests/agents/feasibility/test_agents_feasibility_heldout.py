"""Issue 22's finding: the feasibility threshold comes from records that no model was fitted on.

Before the fix, ``fit_feasibility(records, policy=p)`` took the threshold's records from ``records``, which
are usually the records ``p`` was trained on; now a policy needs ``val_records``, and without a policy the
held-out share is kept from every model fitted inside."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents import BCPolicy, fit_feasibility
from agents.feasibility import hold_out, quantile_threshold


def _key(record) -> str:
    return record.assembly.to_json()


@pytest.fixture(scope="module")
def trained_policy(heldout_validity):
    _, train, _ = heldout_validity
    net = agents.train_bc(train, network="thesis", validity=False, epochs=1, seed=0,
                          train=agents.TrainConfig(progress=False))
    return BCPolicy(net.model, validity=heldout_validity[0])


def test_a_policy_needs_validation_records_it_was_not_trained_on(heldout_validity, trained_policy):
    _, train, held = heldout_validity
    with pytest.raises(ValueError, match=r"with policy=\.\.\., pass val_records= \(records the policy was not "
                                         r"trained on"):
        fit_feasibility(train, "set_size", policy=trained_policy)  # the old behaviour: a slice of `train`
    scorer = fit_feasibility(train, "set_size", policy=trained_policy, val_records=held)
    feasible = [r for r in held if r.feasible]
    assert scorer.train_info["val_feasible"] == len(feasible)
    assert scorer.threshold == quantile_threshold(scorer.scores(feasible), scorer.config.keep_rate)


def test_without_a_policy_the_threshold_records_are_kept_from_every_model(tiny_dataset, monkeypatch):
    import agents.train
    import agents.validity_model

    seen: list[str] = []
    for module, name in ((agents.train, "train_bc"), (agents.validity_model, "fit_validity_model")):
        original = getattr(module, name)

        def spy(records, *args, _original=original, **kwargs):
            seen.extend(_key(r) for r in records)
            return _original(records, *args, **kwargs)

        monkeypatch.setattr(module, name, spy)
    tiny_vm = {"hidden": 16, "layers": 1, "epochs": 1, "min_steps": 20}
    scorer = fit_feasibility(tiny_dataset, "flow", vectors="latent", network="thesis", bc_epochs=1, seed=0,
                             flow={"num_layers": 2, "hidden": 16, "epochs": 2}, validity_model=tiny_vm, progress=False)
    fit, held = hold_out(tiny_dataset, seed=0)
    assert seen and {_key(r) for r in held}.isdisjoint(seen)  # no model saw a held-out record
    assert {_key(r) for r in fit} >= set(seen)
    feasible = [r for r in held if r.feasible]
    assert scorer.train_info["val_feasible"] == len(feasible) > 0
    np.testing.assert_allclose(scorer.threshold, quantile_threshold(scorer.scores(feasible), scorer.config.keep_rate))


def test_hold_out_is_seeded_stratified_and_checked(tiny_dataset):
    fit, held = hold_out(tiny_dataset, 0.25, seed=1)
    again = hold_out(tiny_dataset, 0.25, seed=1)[1]
    assert [_key(r) for r in held] == [_key(r) for r in again]
    assert len(fit) + len(held) == len(tiny_dataset) and all(r.feasible for r in held)
    both = hold_out(tiny_dataset, 0.25, seed=1, infeasible=True)[1]
    assert any(not r.feasible for r in both)
    with pytest.raises(ValueError, match="hold_out.fraction"):
        hold_out(tiny_dataset, 1.0)
