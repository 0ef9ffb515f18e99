"""The feasibility scorers' parts with known answers: the flow, the one-class SVM, the thresholds."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.feasibility import (
    DensityFlow,
    FeasibilityConfig,
    FlowConfig,
    OCSVMConfig,
    SetSizeConfig,
    balanced_threshold,
    fit_flow,
    fit_ocsvm,
    quantile_threshold,
    rates,
)

SMALL_FLOW = FlowConfig(num_layers=4, hidden=32, epochs=40, patience=40, noise_std=0.0, lr=5e-3, batch_size=400)


def test_flow_log_likelihood_is_finite_and_splits_into_its_terms():
    x = np.random.default_rng(0).normal(size=(64, 5)) * [1, 2, 3, 4, 5]
    flow = DensityFlow(5, SMALL_FLOW, seed=0)
    flow.set_standardization(x)
    total, base, logdet = flow.log_likelihood(x, parts=True)
    assert np.isfinite(total).all() and total.shape == (64,)
    np.testing.assert_allclose(total, base + logdet)


def test_flow_inverse_round_trips():
    x = np.random.default_rng(1).normal(size=(200, 6))
    flow, _ = fit_flow(x[:150], x[150:], FlowConfig(num_layers=4, hidden=16, epochs=5), seed=0)
    z, z_back = flow.sample_and_invert(128, seed=3)
    assert torch.allclose(z, z_back, atol=1e-4)


def test_flow_fits_a_gaussian_to_its_entropy():
    """Held-out mean log-likelihood of N(mu, diag(s^2)) data approaches minus its entropy."""
    rng = np.random.default_rng(2)
    s = np.array([0.5, 2.0, 1.0])
    x = rng.normal(size=(3200, 3)) * s + [1.0, -2.0, 0.0]
    flow, info = fit_flow(x[:1600], x[1600:2000], SMALL_FLOW, seed=0)
    entropy = 0.5 * 3 * math.log(2 * math.pi * math.e) + float(np.log(s).sum())
    assert abs(flow.log_likelihood(x[2000:]).mean() + entropy) < 0.1
    assert 1 <= info["best_epoch"] <= info["epochs_run"]


def test_flow_separates_an_outlying_cluster():
    rng = np.random.default_rng(3)
    inl = rng.normal(size=(1500, 4))
    out = rng.normal(size=(200, 4)) + 4.0
    flow, _ = fit_flow(inl[:1000], inl[1000:1300], FlowConfig(num_layers=2, hidden=16, epochs=15, batch_size=250), seed=0)
    assert flow.log_likelihood(inl[1300:]).min() > np.median(flow.log_likelihood(out))


def test_fit_flow_is_deterministic_under_a_seed():
    x = np.random.default_rng(4).normal(size=(120, 3))
    a, _ = fit_flow(x[:100], x[100:], FlowConfig(num_layers=2, hidden=8, epochs=3), seed=7)
    b, _ = fit_flow(x[:100], x[100:], FlowConfig(num_layers=2, hidden=8, epochs=3), seed=7)
    np.testing.assert_array_equal(a.log_likelihood(x), b.log_likelihood(x))


def test_ocsvm_decision_matches_scikit_learn():
    from sklearn.svm import OneClassSVM

    x = np.random.default_rng(5).normal(size=(300, 4)) * [1, 3, 0.5, 2]
    model = fit_ocsvm(x, nu=0.2)
    z = (x - model.mean) / model.scale
    ref = OneClassSVM(kernel="rbf", gamma="scale", nu=0.2).fit(z).decision_function(z)
    np.testing.assert_allclose(model.decision(x), ref, atol=1e-8)
    again = type(model).from_plain(model.to_plain())
    np.testing.assert_array_equal(again.decision(x), model.decision(x))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=1, max_size=200),
       st.floats(0.5, 0.999))
def test_quantile_threshold_keeps_at_least_the_target_share(scores, keep):
    t = quantile_threshold(scores, keep)
    assert np.mean(np.asarray(scores) >= t) >= keep - 1e-12


def test_balanced_threshold_separates_separable_scores():
    s = [0.1, 0.2, 0.3, 0.7, 0.8, 0.9]
    y = [False, False, False, True, True, True]
    t = balanced_threshold(s, y)
    assert rates(s, y, t)["balanced_accuracy"] == 1.0 and 0.3 < t <= 0.7


def test_threshold_errors_say_what_is_missing():
    with pytest.raises(ValueError, match="no feasible validation scores"):
        quantile_threshold([], 0.9)
    with pytest.raises(ValueError, match="feasible and infeasible"):
        balanced_threshold([0.1, 0.2], [True, True])


@pytest.mark.parametrize("bad, match", [
    ({"method": "magic"}, r"FeasibilityConfig.method='magic': is not one of"),
    ({"keep_rate": 1.0}, "keep_rate=1.0"),
    ({"set_size": SetSizeConfig(binary=True)}, r"set_size.binary=True applies to method='set_size' only"),
    ({"set_size": {"binary": 1}}, r"SetSizeConfig.binary=1: must be True or False"),
    ({"ocsvm": OCSVMConfig(nu=0.5), "flow": 3}, r"FeasibilityConfig.flow=3: must be a FlowConfig"),
    ({"bc_epochs": 0}, "bc_epochs=0"),
    ({"vectors": "pixels"}, r"FeasibilityConfig.vectors='pixels': is not one of \('latent', 'validity'\)"),
    ({"ocsvm": {"nu": 0.0}}, r"OCSVMConfig.nu=0.0: must be a finite number in \(0, 1\]"),
])
def test_config_rejects_bad_values(bad, match):
    with pytest.raises(ValueError, match=match):
        FeasibilityConfig(**bad)


def test_config_round_trips_through_a_dict():
    cfg = FeasibilityConfig(method="flow", vectors="latent", network="thesis", flow=FlowConfig(num_layers=3),
                            ocsvm=OCSVMConfig(nu=0.3))
    assert FeasibilityConfig.from_dict(cfg.to_dict()) == cfg
    assert cfg.name == "flow[latent, thesis]" and cfg.uses_network and not cfg.uses_validity_model
