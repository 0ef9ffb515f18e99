"""The 3D learned validity model (agents/validity_model3d.py, agents/validity_features3d.py): its inputs, the
composition with the level's rule (exact when the facts are exact), fitting on real frames3d tables, and
planning through ``train_bc(data, validity=True)`` without the simulator."""

from __future__ import annotations

import numpy as np
import pytest
from test_agents_bc_policy import forbid_simulation

import agents
from agents.bc_policy import BCPolicy
from agents.validity_features3d import MAX_VARIANTS_3D, PAIR_DIM, REACH_DIM, grasp_features3d
from agents.validity_model3d import ValidityModel3D, ValidityModel3DConfig, fit_validity_model3d
from asp_gym.sim.motion3d import PartPose, grasp_frame, grasps_for


@pytest.fixture(scope="module")
def frames_records(tmp_path_factory):
    """A real frames3d expert dataset: 24 assemblies of 3-5 parts (MuJoCo checks; a few seconds)."""
    import experts

    path = tmp_path_factory.mktemp("data") / "frames3d"
    experts.generate_dataset(path, 24, level="frames3d", min_parts=3, max_parts=5, workers=1, progress=False,
                             seed=5, shard_size=24)
    return experts.load_dataset(path)


@pytest.fixture(scope="module")
def fitted(frames_records):
    return fit_validity_model3d(frames_records, ValidityModel3DConfig(hidden=64, min_steps=600), seed=0,
                                progress=False, num_threads=1)


def _exact(model: ValidityModel3D, rec) -> None:
    """Replace the model's learned facts of ``rec`` by the table's own (probabilities 0 / 1)."""
    t = rec.table
    n, k = t.reachable.shape
    shift = np.arange(n, dtype=np.int64)[None, None, :]
    model._cache[rec.assembly] = (t.reachable.astype(float), ((t.blocked_by[:, :, None] >> shift) & 1).astype(float),
                                  ((t.holder_blocked[:, :, None] >> shift) & 1).astype(float), np.array(t.neighbours),
                                  np.array(t.grounded), t.stability)


def test_features_follow_the_grasps_of_the_level(frames_records):
    rec = frames_records[0]
    f = grasp_features3d(rec.assembly)
    n = rec.num_parts
    assert f.reach.shape == (n, MAX_VARIANTS_3D, REACH_DIM) and f.pair.shape == f.hold.shape == (n, MAX_VARIANTS_3D, n,
                                                                                                   PAIR_DIM)
    poses = [PartPose.of(p) for p in rec.assembly.parts]
    counts = [len(grasps_for(p)) for p in poses]
    assert f.variant_mask.sum(1).tolist() == counts
    kt = rec.table.reachable.shape[1]
    assert max(counts) == kt and not rec.table.reachable[~f.variant_mask[:, :kt].numpy()].any()
    p, R = grasp_frame(poses[0], grasps_for(poses[0])[0])  # the default robot's base is the world origin
    np.testing.assert_allclose(f.reach[0, 0, :3].numpy(), p, atol=1e-6)
    np.testing.assert_allclose(f.reach[0, 0, 6:15].numpy(), R.reshape(-1), atol=1e-6)
    assert float(f.pair[0, 0, 0].abs().sum()) == 0.0 and float(f.hold[1, 0, 1].abs().sum()) == 0.0
    assert bool(f.grounded.any()) and np.array_equal(f.neighbours, rec.table.neighbours)


def test_exact_facts_compose_to_the_levels_rule_and_pairwise_terms_miss_the_set(frames_records):
    model = ValidityModel3D(robot=frames_records.robot, hold_budget=1)
    pairwise = model.with_set_terms("none")
    differs = 0
    for rec in frames_records:
        n = rec.num_parts
        states = np.arange(1 << n, dtype=np.int64)
        truth = rec.table.valid_action_masks(states)
        _exact(model, rec)
        _exact(pairwise, rec)
        np.testing.assert_array_equal(model.valid_probabilities(rec.assembly, states) >= 0.5, truth)
        loose = pairwise.valid_probabilities(rec.assembly, states) >= 0.5
        assert not (truth & ~loose).any()  # dropping set terms only ever allows more
        differs += int((loose != truth).sum())
        assert model.predict_table(rec.assembly) == rec.table
    assert differs > 0  # the level's set-dependent terms matter on these assemblies


def test_fitted_model_learns_the_tables_and_survives_plain_data(fitted, frames_records):
    assert fitted.hold_budget == 1 and fitted.train_info["num_pair_samples"] > 0
    wrong = total = 0
    for rec in frames_records:
        n = rec.num_parts
        states = np.arange(1 << n, dtype=np.int64)
        pred = fitted.valid_probabilities(rec.assembly, states)
        assert pred.shape == (len(states), n) and ((pred >= 0) & (pred <= 1)).all()
        wrong += int(((pred >= 0.5) != rec.table.valid_action_masks(states)).sum())
        total += pred.size
    assert wrong / total < 0.05, wrong / total  # on its training tables
    again = ValidityModel3D.from_plain(fitted.to_plain())
    rec = frames_records[1]
    np.testing.assert_allclose(again.valid_probabilities(rec.assembly, [0, 1, 3]),
                               fitted.valid_probabilities(rec.assembly, [0, 1, 3]))
    with pytest.raises(ValueError, match="not a stored 3D validity model"):
        ValidityModel3D.from_plain({"config": {}})


def test_wrong_inputs_are_one_line_errors(frames_records, tiny_dataset):
    with pytest.raises(ValueError, match="set_terms='both' is not one of"):
        ValidityModel3DConfig(set_terms="both")
    with pytest.raises(ValueError, match="not of the 'frames3d' level"):
        fit_validity_model3d(tiny_dataset[:2], progress=False)
    with pytest.raises(ValueError, match="no records"):
        fit_validity_model3d([], progress=False)
    with pytest.raises(ValueError, match="is for another level"):
        agents.train_bc(frames_records, validity=agents.ValidityModelConfig(), epochs=1, progress=False)
    with pytest.raises(ValueError, match="is for another level"):
        agents.train_bc(tiny_dataset[:4], validity=ValidityModel3DConfig(), epochs=1, progress=False)


def test_train_bc_with_validity_plans_3d_without_the_simulator(frames_records, tmp_path, monkeypatch):
    import asp_gym.sim.checker3d

    pol = agents.train_bc(frames_records, validity=ValidityModel3DConfig(hidden=64, min_steps=600), epochs=1,
                          progress=False)
    assert isinstance(pol.validity, ValidityModel3D) and pol.head == "validity"
    path = tmp_path / "bc3d_validity.pt"
    pol.save(path)
    loaded = BCPolicy.load(path)
    assert isinstance(loaded.validity, ValidityModel3D) and loaded.head == "validity"
    recs = [r for r in frames_records if r.feasible]
    attempted = forbid_simulation(monkeypatch)
    for name in ("__init__", "table", "facts", "check_direct"):
        monkeypatch.setattr(asp_gym.sim.checker3d.FramesChecker, name,
                            lambda *a, name=name, **k: attempted.append(f"FramesChecker.{name}"))
    plans = [pol.plan(r.assembly, max_sequences=3) for r in recs]
    again = [loaded.plan(r.assembly, max_sequences=3) for r in recs]
    minv = [pol.plan(r.assembly, head="network_min_validity", max_sequences=1) for r in recs]
    assert attempted == []
    monkeypatch.undo()
    assert [[p.sequence for p in x] for x in again] == [[p.sequence for p in x] for x in plans]
    assert all(p.forward_passes == 0 for p in plans) and all(p.forward_passes > 0 for p in minv)
    ok = [bool(x) and r.table.is_valid_sequence(x[0].sequence) for r, x in zip(recs, plans, strict=True)]
    assert sum(ok) >= 0.8 * len(recs), ok  # its own training assemblies


def test_a_learned_stability_rule_is_fitted_with_the_model_and_composes(frames_records):
    from agents.stability_model3d import LearnedHoldState

    with pytest.raises(ValueError, match="stability network was not fitted"):
        ValidityModel3D().with_set_terms("learned")
    cfg = ValidityModel3DConfig(hidden=32, min_steps=50, set_terms="learned", stability_epochs=80)
    vm = fit_validity_model3d(frames_records, cfg, seed=0, progress=False, num_threads=1)
    assert vm.stability_fitted and len(vm.train_info["stability_history"]) == 80
    assert vm.train_info["stability_history"][-1] < vm.train_info["stability_history"][0]
    agree = total = 0
    for rec in frames_records:
        learned = LearnedHoldState(vm.stability_net, rec.assembly)
        for s in range(1, 1 << rec.num_parts):
            agree += learned.held_parts(s) == rec.table.stability.held_parts(s)
            total += 1
    assert agree >= 0.9 * total, agree / total  # its training states
    again = ValidityModel3D.from_plain(vm.to_plain())
    assert again.stability_fitted and again.config.set_terms == "learned"
    rec = frames_records[2]
    states = list(range(1 << rec.num_parts))
    np.testing.assert_allclose(again.valid_probabilities(rec.assembly, states),
                               vm.valid_probabilities(rec.assembly, states))
    ruled = vm.with_set_terms("rule")
    _exact(vm, rec)  # exact pairwise facts: only the stability terms can differ from the table
    _exact(ruled, rec)
    np.testing.assert_array_equal(ruled.valid_probabilities(rec.assembly, states) >= 0.5,
                                  rec.table.valid_action_masks(np.array(states)))
    wrong = (vm.valid_probabilities(rec.assembly, states) >= 0.5) != rec.table.valid_action_masks(np.array(states))
    assert wrong.mean() <= 0.1
