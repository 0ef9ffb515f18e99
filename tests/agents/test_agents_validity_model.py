"""Learned validity model: features, exact composition of the facts, targets, fitting, persistence."""

import numpy as np
import pytest
import torch

from agents.validity_model import (
    PAIR_DIM,
    REACH_DIM,
    ValidityModel,
    ValidityModelConfig,
    _targets,
    fit_validity_model,
    grasp_features,
)
from asp_gym import Assembly, Part, PartType, ValidityTable
from asp_gym.sim.grasps import MAX_VARIANTS, grasp_variants

L, S = PartType.LONG_PROFILE, PartType.SHORT_PROFILE


def _exact_facts(table):
    n = table.num_parts
    bits = (table.blocked_by[:, :, None] >> np.arange(n)[None, None, :]) & 1
    return table.reachable.astype(float), bits.astype(float), table.neighbours, table.first_allowed


def test_features_known_geometry():
    a = Assembly((Part(L, 500, 0, 0), Part(L, 500, 20, 0)))
    f = grasp_features(a)
    assert f.reach.shape == (2, MAX_VARIANTS, REACH_DIM) and f.pair.shape == (2, MAX_VARIANTS, 2, PAIR_DIM)
    assert int(f.variant_mask[0].sum()) == len(grasp_variants(L))
    k = [v.name for v in grasp_variants(L)].index("across+0")  # tool frame = world frame at part 0's centre
    tx, ty = f.pair[0, k, 1, :2].tolist()
    assert tx == pytest.approx(0.0, abs=1e-6) and ty == pytest.approx(0.02, abs=1e-7)  # 20 mm = 0.02 m
    in_model_units = ValidityModel(ValidityModelConfig(hidden=4, layers=1)).features(a)  # pair lengths in dm
    assert float(in_model_units.pair[0, k, 1, 1]) == pytest.approx(0.2, abs=1e-6)
    torch.testing.assert_close(in_model_units.reach, f.reach)  # the grasp pose in m
    assert torch.all(f.pair[0, :, 0] == 0) and torch.all(f.pair[1, :, 1] == 0)  # no self pairs
    assert list(f.neighbours) == [2, 1] and list(f.first_allowed) == [True, True]


def test_composition_with_exact_facts_reproduces_the_table(toy_records, monkeypatch):
    vm = ValidityModel(ValidityModelConfig(hidden=8, layers=1))
    for rec in toy_records:
        facts = _exact_facts(rec.table)
        monkeypatch.setattr(vm, "facts", lambda _a, facts=facts: facts)
        states = np.arange(1 << rec.num_parts)
        p = vm.valid_probabilities(rec.assembly, states)
        np.testing.assert_array_equal(p > 0.5, rec.table.valid_action_masks(states))
        assert np.all((p < 1e-9) | (p > 1 - 1e-9))
        assert vm.predict_table(rec.assembly) == rec.table


def test_composition_probabilities(monkeypatch):
    vm = ValidityModel(ValidityModelConfig(hidden=8, layers=1))
    # part 0: two variants (reach 0.5 and 1.0), the second blocked by part 1 with p 0.8; part 1 always free
    pr = np.array([[0.5, 1.0], [1.0, 0.0]])
    pb = np.zeros((2, 2, 2))
    pb[0, 1, 1] = 0.8
    monkeypatch.setattr(vm, "facts", lambda _a: (pr, pb, np.array([2, 1]), np.array([True, True])))
    p = vm.valid_probabilities(None, [0, 2, 1])
    free = 1 - (1 - 0.5) * (1 - 1.0 * 0.2)  # state {1}: variant 1 survives with 0.2
    np.testing.assert_allclose(p, [[1.0, 1.0], [free, 0.0], [0.0, 1.0]])


def test_targets_match_the_table(toy_records):
    rec = toy_records[2]
    f = grasp_features(rec.assembly)
    reach, block, pmask = _targets(rec.table, f)
    k = rec.table.reachable.shape[1]
    np.testing.assert_array_equal(reach[:, :k].numpy() > 0.5, rec.table.reachable)
    r, b, _, _ = _exact_facts(rec.table)
    np.testing.assert_array_equal(block[:, :k].numpy(), b)
    assert not pmask[np.arange(rec.num_parts), :, np.arange(rec.num_parts)].any()


def state_validity_error(table_of, records) -> float:
    """Fraction of (state, unplaced part) pairs, over every state of every record, where ``table_of(record)``
    disagrees with the record's stored (MuJoCo) validity table."""
    wrong = total = 0
    for r in records:
        n = r.num_parts
        states = np.arange(1 << n)
        truth = r.solution.table.valid_action_masks(states)
        unplaced = ((states[:, None] >> np.arange(n)) & 1) == 0
        wrong += int((table_of(r).valid_action_masks(states) != truth)[unplaced].sum())
        total += int(unplaced.sum())
    return wrong / total


def always_valid(r) -> ValidityTable:
    """The trivial model: every grasp reachable and never blocked (contact and profiles-first kept)."""
    t = r.solution.table
    return ValidityTable(np.ones_like(t.reachable), np.zeros_like(t.blocked_by), t.neighbours, t.first_allowed)


def test_fit_generalises_to_held_out_assemblies(heldout_validity):
    """Fitted on 47 real assemblies, tested on 13 others (every state, every unplaced part).

    Measured (seed 0): held-out error 0.030 (training split 0.004); the always-valid model 0.115, the
    untrained model 0.60. The bound 0.06 is half the always-valid model's error.
    """
    vm, train, held_out = heldout_validity
    assert len(held_out) == 13 and not {r.index for r in train} & {r.index for r in held_out}
    hist = vm.train_info["history"]
    assert hist[-1]["block_bce"] < 0.5 * hist[0]["block_bce"]
    fitted = state_validity_error(lambda r: vm.predict_table(r.assembly), held_out)
    assert fitted < 0.06
    assert state_validity_error(lambda r: vm.predict_table(r.assembly), train) < 0.06
    assert state_validity_error(always_valid, held_out) > 0.1
    with torch.random.fork_rng():
        torch.manual_seed(0)
        untrained = ValidityModel(vm.config)
    assert state_validity_error(lambda r: untrained.predict_table(r.assembly), held_out) > 0.3


def test_fitted_model_persists_and_keeps_its_robot(heldout_validity, offset_dataset):
    vm, _, held_out = heldout_validity
    back = ValidityModel.from_plain(vm.to_plain())
    a = held_out[0].assembly
    np.testing.assert_allclose(back.valid_probabilities(a, [0, 1]), vm.valid_probabilities(a, [0, 1]))
    assert back.robot == vm.robot and back.config == vm.config
    with pytest.raises(ValueError, match="no records"):
        fit_validity_model([], ValidityModelConfig(epochs=1))
    off = fit_validity_model(offset_dataset[:5], ValidityModelConfig(hidden=8, layers=1, epochs=1, min_steps=5))
    assert off.robot.name == "iiwa7_offset"  # from Dataset.robot
    assert ValidityModel.from_plain(off.to_plain()).robot == off.robot
    b = offset_dataset[0].assembly
    torch.testing.assert_close(off.features(b).reach, grasp_features(b, robot="iiwa7_offset").reach)
    assert not torch.allclose(off.features(b).reach, grasp_features(b).reach)


_PAIR_LENGTHS = [0, 1, 2, 7, 8]  # the pair inputs that are lengths: tool-frame x, y, distance; part-frame x, y


def test_stored_models_see_their_old_numbers(toy_records):
    """A model stored before the unit fields existed loads with the decimetres it was trained on: its
    facts from the metres of asp_gym.geometry equal those of the old inputs (pair lengths in dm, x 10)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(5)
        model = ValidityModel(ValidityModelConfig(hidden=16, layers=2)).eval()
    plain = model.to_plain()
    for key in ("reach_unit_m", "pair_unit_m"):
        plain["config"].pop(key)
    loaded = ValidityModel.from_plain(plain)
    assert (loaded.config.reach_unit_m, loaded.config.pair_unit_m) == (1.0, 0.1)
    for rec in toy_records:
        si = grasp_features(rec.assembly)  # metres
        old_pair = si.pair.clone()
        old_pair[..., _PAIR_LENGTHS] *= 10.0  # the old code's decimetres
        assert float((old_pair - si.pair).abs().max()) > 0.5  # the units matter: the old numbers differ
        with torch.no_grad():
            pr = torch.sigmoid(loaded.reach(si.reach).squeeze(-1)) * si.variant_mask
            pb = torch.sigmoid(loaded.block(old_pair).squeeze(-1))
        n = pb.shape[0]
        pb = pb * (1.0 - torch.eye(n)).unsqueeze(1) * si.variant_mask.unsqueeze(-1)
        new_pr, new_pb, _, _ = loaded.facts(rec.assembly)
        assert np.abs(new_pr - pr.numpy()).max() < 1e-5 and np.abs(new_pb - pb.numpy()).max() < 1e-5


def test_a_model_in_other_units_reads_them():
    cfg = ValidityModelConfig(hidden=4, layers=1, reach_unit_m=0.01, pair_unit_m=1.0)
    a = Assembly((Part(L, 500, 0, 0), Part(L, 500, 20, 0)))
    f, si = ValidityModel(cfg).features(a), grasp_features(a)
    r = PAIR_DIM - 3  # the pair's last columns: the tcp's distance from the base (a reach length) and azimuth
    torch.testing.assert_close(f.pair[..., :r], si.pair[..., :r])
    torch.testing.assert_close(f.pair[..., r], si.pair[..., r] * 100.0)
    torch.testing.assert_close(f.reach[..., :3], si.reach[..., :3] * 100.0)  # x, y, radius in cm
    torch.testing.assert_close(f.reach[..., 3:], si.reach[..., 3:])
    with pytest.raises(ValueError, match="ValidityModelConfig.pair_unit_m"):
        ValidityModelConfig(pair_unit_m=0.0)
