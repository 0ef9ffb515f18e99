"""``agents.fit_feasibility`` on the 3D level (issue 21): the defaults work on a frames3d dataset, every
method that can run there scores an ``Assembly3D`` without the simulator, the others are refused in one line."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import agents
from agents import FeasibilityScorer, fit_feasibility
from agents.feasibility import FlowConfig, default_config, hold_out
from agents.feasibility.scorer import JOINT_FLOOR

TINY_FLOW = FlowConfig(num_layers=2, hidden=16, epochs=3, patience=3)


@pytest.fixture(scope="module")
def frames_records(tmp_path_factory):
    """A real frames3d expert dataset: 24 assemblies of 3-4 parts, some infeasible (MuJoCo; a few seconds)."""
    import experts

    path = tmp_path_factory.mktemp("data") / "frames3d"
    experts.generate_dataset(path, 24, level="frames3d", min_parts=3, max_parts=4, infeasible_fraction=0.3,
                             workers=1, progress=False, seed=5, shard_size=24)
    data = experts.load_dataset(path)
    assert data.level == "frames3d" and any(not r.feasible for r in data) and sum(r.feasible for r in data) >= 8
    return data


@pytest.fixture(scope="module")
def split(frames_records):
    return hold_out(frames_records, 0.3, seed=0, infeasible=True)


@pytest.fixture(scope="module")
def frames_policy(split):
    return agents.train_bc([r for r in split[0] if r.feasible], epochs=2, progress=False, validity=False)


def test_defaults_fit_on_frames3d_and_score_an_assembly3d(frames_records):
    from agents.validity_model3d import ValidityModel3D

    scorer = fit_feasibility(frames_records, bc_epochs=1, progress=False, validity_model=TINY_VALIDITY)
    assert scorer.config == replace(default_config("frames3d"), bc_epochs=1, validity_model=TINY_VALIDITY)
    assert scorer.method == "validity" and scorer.network is None and isinstance(scorer.validity, ValidityModel3D)
    a = next(r for r in frames_records if r.feasible).assembly  # a feasible frame stands: a finite score
    assert a.level == "frames3d" and np.isfinite(scorer(a)) and isinstance(scorer.predict(a), bool)
    assert scorer.threshold_info["validation"]["feasible_kept"] >= scorer.config.keep_rate


@pytest.mark.parametrize("changes", [{"method": "set_size"}, {"method": "flow", "flow": TINY_FLOW},
                                     {"method": "ocsvm"}, {"method": "set_size", "set_size": {"final_stability": True}},
                                     {"method": "joint", "flow": TINY_FLOW}])
def test_every_3d_method_scores_without_the_simulator(split, frames_policy, changes, tmp_path, monkeypatch):
    from test_agents_bc_policy import forbid_simulation

    train, held = split
    scorer = fit_feasibility(train, policy=frames_policy, val_records=held, progress=False, seed=0, **changes)
    assert scorer.config.vectors == "latent"
    back = FeasibilityScorer.load(scorer.save(tmp_path / "s.pt"))
    assemblies = [r.assembly for r in held]
    attempted = forbid_simulation(monkeypatch)
    s = scorer.scores(held)
    assert s.shape == (len(held),) and np.isfinite(s).all() and not attempted
    np.testing.assert_array_equal(back.scores(assemblies), s)


def test_set_size_is_the_network_planners_best_sequence_score_exactly(split, frames_policy):
    from asp_gym.stability import stability_facts

    train, held = split
    plain = fit_feasibility(train, "set_size", policy=frames_policy, val_records=held, progress=False,
                            set_size={"final_stability": False})  # on by default on this level
    stands = fit_feasibility(train, "set_size", policy=frames_policy, val_records=held, progress=False,
                             set_size={"final_stability": True})
    for rec in held:
        a = rec.assembly
        plans = frames_policy.plan(a, head="network", threshold=0.0, max_sequences=1)
        assert plain(a) == pytest.approx(plans[0].score)  # 3-4 parts: exact, the planner's top plan
        upright = stability_facts(a).num_held((1 << a.num_parts) - 1) == 0
        assert stands(a) == (pytest.approx(plain(a)) if upright else 0.0)
        if rec.feasible:
            assert upright  # a feasible frame stands when finished: the rule never rejects one


def test_records_of_two_levels_are_refused_in_one_line(frames_records, tiny_dataset):
    with pytest.raises(ValueError, match=r"the records mix levels \['flat', 'frames3d'\]"):
        fit_feasibility(list(frames_records) + list(tiny_dataset))


TINY_VALIDITY = {"hidden": 32, "layers": 2, "min_steps": 60, "epochs": 2}


def _brute_best_sequence(model, a) -> float:
    """max over every order of the smallest step probability of the 3D validity model (3-4 parts: 24 orders)."""
    from itertools import permutations

    best = 0.0
    for order in permutations(range(a.num_parts)):
        state, worst = 0, 1.0
        for part in order:
            worst = min(worst, float(model.valid_probabilities(a, [state])[0, part]))
            state |= 1 << part
        best = max(best, worst)
    return best


def test_validity_on_3d_is_the_3d_models_best_sequence_score_and_saves_by_level(split, tmp_path, monkeypatch):
    from test_agents_bc_policy import forbid_simulation

    from agents.validity_model3d import ValidityModel3D

    train, held = split
    scorer = fit_feasibility(train, "validity", val_records=held, progress=False, seed=0,
                             validity_model=TINY_VALIDITY)
    vm = scorer.validity
    assert isinstance(vm, ValidityModel3D) and vm.config.set_terms == "rule"
    assert (vm.config.hidden, vm.config.layers, vm.config.min_steps) == (32, 2, 60)  # the shared fields
    assert scorer.train_info["validity_model"]["records"] == sum(r.feasible for r in train)  # feasible only
    attempted = forbid_simulation(monkeypatch)
    s = scorer.scores(held)
    assert not attempted and ((0.0 <= s) & (s <= 1.0)).all()
    for rec, got in zip(held, s, strict=True):
        assert got == pytest.approx(_brute_best_sequence(vm, rec.assembly), abs=1e-12)
    back = FeasibilityScorer.load(scorer.save(tmp_path / "v.pt"))
    assert isinstance(back.validity, ValidityModel3D) and back.threshold == scorer.threshold
    np.testing.assert_array_equal(back.scores(held), s)


def test_flow_on_3d_validity_vectors_fits_and_scores(split):
    train, held = split
    scorer = fit_feasibility(train, "flow", vectors="validity", val_records=held, progress=False, seed=0,
                             validity_model=TINY_VALIDITY, flow=TINY_FLOW)
    assert scorer.name == "flow[validity]" and scorer.vectors([held[0].assembly]).shape == (1, 4)
    assert np.isfinite(scorer.scores(held)).all()


def test_joint_is_the_smaller_standardised_score_and_rejects_frames_that_fall(split, frames_policy):
    from agents.feasibility.score_functions import joint_scale
    from asp_gym.stability import stability_facts

    train, held = split
    joint = fit_feasibility(train, "joint", policy=frames_policy, val_records=held, progress=False, flow=TINY_FLOW,
                            seed=0)
    plain = fit_feasibility(train, "set_size", policy=frames_policy, val_records=held, progress=False,
                            set_size={"final_stability": False})
    flow = fit_feasibility(train, "flow", policy=frames_policy, val_records=held, progress=False, flow=TINY_FLOW,
                           seed=0)
    feas = [r.assembly for r in train if r.feasible]
    assert joint.joint_scale == joint_scale(plain.scores, flow.scores, feas)  # the same flow, the same seed
    (mb, rb), (mf, rf) = joint.joint_scale["set_size"], joint.joint_scale["flow"]
    b = np.clip(plain.scores(held), 1e-6, 1 - 1e-6)
    expect = np.minimum((np.log(b / (1 - b)) - mb) / rb, (flow.scores(held) - mf) / rf)
    stands = np.array([stability_facts(r.assembly).num_held((1 << r.num_parts) - 1) == 0 for r in held])
    got = joint.scores(held)
    np.testing.assert_allclose(got[stands], expect[stands], rtol=1e-6)
    assert (got[~stands] == JOINT_FLOOR).all() and JOINT_FLOOR < got[stands].min() and np.isfinite(joint.threshold)
