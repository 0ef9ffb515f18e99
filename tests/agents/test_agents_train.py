"""Behaviour cloning and checkpoints."""

import numpy as np
import pytest
import torch

import agents
from agents.graph_data import build_samples
from agents.model import GANConfig, GraphAssemblyNetwork
from agents.train import TrainConfig, bc_loss, evaluate_loss, split_assemblies, train_model


def test_bc_loss_terms(toy_records):
    ds = build_samples(toy_records)
    b = next(ds.batches(1000))
    logits = torch.zeros(b.x_part.shape[:2])
    loss, parts = bc_loss(logits, b, reg_weight=0.3)
    assert parts["bce"] == pytest.approx(np.log(2), rel=1e-5)  # p = 0.5 everywhere
    frac_placed = float(b.flags[b.part_mask].mean())
    assert parts["reg"] == pytest.approx(0.5 * frac_placed, rel=1e-5)
    assert float(loss) == pytest.approx(np.log(2) + 0.3 * 0.5 * frac_placed, rel=1e-5)


def test_training_reduces_loss(toy_records):
    ds = build_samples(toy_records)
    cfg = GANConfig(hidden_channels=32, variant="improved")
    torch.manual_seed(0)
    before = evaluate_loss(GraphAssemblyNetwork(cfg), ds)
    model, info = train_model(ds, cfg, TrainConfig(epochs=40, batch_size=4, val_fraction=0, progress=False))
    after = evaluate_loss(model, ds)
    assert after < 0.7 * before
    assert len(info["history"]) == 40 and info["history"][-1]["train_loss"] < info["history"][0]["train_loss"]


def test_train_bc_api_seeding_and_early_stopping(toy_records):
    p1 = agents.train_bc(toy_records, epochs=3, seed=1, hidden_channels=16, batch_size=8, progress=False,
                         val_fraction=0.25, patience=1)
    p2 = agents.train_bc(toy_records, epochs=3, seed=1, hidden_channels=16, batch_size=8, progress=False,
                         val_fraction=0.25, patience=1)
    assert isinstance(p1, agents.BCPolicy)
    for (k, v), (_, w) in zip(p1.model.state_dict().items(), p2.model.state_dict().items(), strict=True):
        assert torch.equal(v, w), k
    info = p1.train_info
    assert info["num_val_samples"] > 0 and "val_loss" in info["history"][0]
    assert info["stopped"] in ("epochs", "early_stopping")
    with pytest.raises(TypeError, match="unknown option"):
        agents.train_bc(toy_records, epochs=1, nonsense=3)


def test_train_bc_with_validity_model(tmp_path, toy_records):
    pol = agents.train_bc(toy_records, epochs=1, hidden_channels=8, progress=False, validity=True, validity_epochs=1,
                          validity_min_steps=20)
    assert pol.validity is not None and pol.head == "valid" and pol.threshold == 0.5
    assert pol.train_info["validity_model"]["num_pair_samples"] > 0
    pol.save(tmp_path / "v.pt")
    back = agents.BCPolicy.load(tmp_path / "v.pt")
    a = toy_records[0].assembly
    np.testing.assert_allclose(back.probabilities(a, [0, 1]), pol.probabilities(a, [0, 1]))
    with pytest.raises(ValueError, match="StateDataset"):
        agents.train_bc(build_samples(toy_records), epochs=1, hidden_channels=8, progress=False, validity=True)


def test_split_is_by_assembly(toy_records):
    ds = build_samples(toy_records)
    tr, va = split_assemblies(ds, 0.5, seed=0)
    assert tr.num_assemblies + va.num_assemblies == ds.num_assemblies
    assert len(tr) + len(va) == len(ds)


def test_checkpoint_round_trip(tmp_path, toy_records):
    pol = agents.train_bc(toy_records, epochs=1, variant="improved", hidden_channels=16, progress=False)
    path = pol.save(tmp_path / "sub" / "bc.pt")
    back = agents.BCPolicy.load(path)
    assert back.config == pol.config
    a = toy_records[2].assembly
    np.testing.assert_allclose(back.probabilities(a, [0, 1, 3]), pol.probabilities(a, [0, 1, 3]))
    assert back.train_info["history"] == pol.train_info["history"]
    payload = torch.load(path, weights_only=True)
    assert payload["format"] == "asp_gym.bc" and payload["version"] == 1
    assert {"torch", "torch_geometric", "asp_gym"} <= set(payload["versions"])


def test_checkpoint_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        agents.BCPolicy.load(tmp_path / "missing.pt")
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="corrupt.pt"):
        agents.BCPolicy.load(bad)
    other = tmp_path / "other.pt"
    torch.save({"format": "something.else"}, other)
    with pytest.raises(ValueError, match="not a asp_gym.bc checkpoint"):
        agents.BCPolicy.load(other)
    m = GraphAssemblyNetwork(hidden_channels=8)
    path = agents.save_checkpoint(tmp_path / "ok.pt", m)
    payload = torch.load(path, weights_only=True)
    payload["config"]["hidden_channels"] = 9  # weights no longer fit
    torch.save(payload, tmp_path / "incompatible.pt")
    with pytest.raises(ValueError, match="incompatible"):
        agents.BCPolicy.load(tmp_path / "incompatible.pt")
    payload["version"] = 99
    torch.save(payload, tmp_path / "future.pt")
    with pytest.raises(ValueError, match="version"):
        agents.BCPolicy.load(tmp_path / "future.pt")
