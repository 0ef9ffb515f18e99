"""Behaviour cloning: the loss, training, early stopping, seeding, the defaults of train_bc."""

import dataclasses

import numpy as np
import pytest
import torch

import agents
import agents.train
from agents import TrainConfig, ValidityModelConfig, network_config
from agents.model import GraphAssemblyNetwork
from agents.samples import build_samples
from agents.step_scores import head_spec
from agents.train import bc_loss, evaluate_loss, learning_rate, split_assemblies, train_network
from agents.validity_model import ValidityModel, fit_validity_model

QUIET = TrainConfig(epochs=1, progress=False)
TINY_VALIDITY = ValidityModelConfig(hidden=16, layers=1, epochs=1, min_steps=20)


def test_bc_loss_terms(toy_records):
    ds = build_samples(toy_records)
    b = next(ds.batches(1000))
    logits = torch.zeros(b.x_part.shape[:2])
    loss, parts = bc_loss(logits, b, reg_weight=0.3)
    assert parts["bce"] == pytest.approx(np.log(2), rel=1e-5)  # p = 0.5 everywhere
    frac_placed = float(b.flags[b.part_mask].mean())
    assert 0 < frac_placed < 1
    assert parts["reg"] == pytest.approx(0.5 * frac_placed, rel=1e-5)
    assert float(loss) == pytest.approx(np.log(2) + 0.3 * 0.5 * frac_placed, rel=1e-5)
    # confident, correct logits: the BCE vanishes and the regulariser counts predicted-placed parts only
    good = torch.where(b.target > 0.5, 20.0, -20.0)
    loss, parts = bc_loss(good, b, reg_weight=0.3)
    assert parts["bce"] < 1e-6 and parts["reg"] < 1e-6
    b.target = None
    with pytest.raises(ValueError, match="targets"):
        bc_loss(logits, b)


def test_training_reduces_loss(toy_records):
    ds = build_samples(toy_records)
    cfg = network_config("relational", hidden_channels=32)
    with torch.random.fork_rng():
        torch.manual_seed(0)
        before = evaluate_loss(GraphAssemblyNetwork(cfg), ds)
    model, info = train_network(ds, cfg, TrainConfig(epochs=20, batch_size=8, val_fraction=0, progress=False))
    after = evaluate_loss(model, ds)
    assert after < 0.5 * before  # measured: 0.28 * before
    assert len(info["history"]) == 20 and info["history"][-1]["train_loss"] < info["history"][0]["train_loss"]
    assert info["stopped"] == "epochs" and info["num_val_samples"] == 0 and not model.training


def test_early_stopping_keeps_the_best_weights(toy_records):
    samples = build_samples(toy_records)
    tc = TrainConfig(epochs=30, batch_size=4, lr=0.05, val_fraction=0.25, patience=2, seed=1, progress=False)
    model, info = train_network(samples, network_config("thesis", hidden_channels=16), tc)
    val_losses = [h["val_loss"] for h in info["history"]]
    assert info["stopped"] == "early_stopping" and len(val_losses) < tc.epochs
    best = int(np.argmin(val_losses))
    assert info["best_epoch"] == best + 1 and info["best_val_loss"] == val_losses[best]
    assert len(val_losses) == best + 1 + tc.patience  # stopped after `patience` epochs without improvement
    assert val_losses[-1] != val_losses[best]  # so the last epoch's weights are not the best ones ...
    _, val = split_assemblies(samples, tc.val_fraction, tc.seed)
    assert evaluate_loss(model, val, reg_weight=tc.reg_weight, seed=tc.seed) == pytest.approx(val_losses[best])


def test_one_cycle_learning_rate():
    one = TrainConfig(lr=0.01, lr_schedule="one_cycle")
    assert learning_rate(one, 0.0) == pytest.approx(0.01 / 25)
    assert learning_rate(one, 0.15) == pytest.approx((0.01 / 25 + 0.01) / 2)  # linear warm-up
    assert learning_rate(one, 0.3) == pytest.approx(0.01)  # the peak
    assert learning_rate(one, 0.65) == pytest.approx((0.01 + 0.01 / 25e4) / 2)  # half way down the cosine
    assert learning_rate(one, 1.0) == pytest.approx(0.01 / 25e4)
    rates = [learning_rate(one, p) for p in np.linspace(0, 1, 101)]
    peak = int(np.argmax(rates))
    assert peak == 30 and np.all(np.diff(rates[:peak + 1]) > 0) and np.all(np.diff(rates[peak:]) < 0)
    assert learning_rate(dataclasses.replace(one, lr_schedule="constant"), 0.7) == 0.01


def test_one_cycle_training_sets_the_rate_per_batch(toy_records, monkeypatch):
    seen = []
    real_step = torch.optim.Adam.step

    def spy_step(self, *args, **kw):
        seen.append(self.param_groups[0]["lr"])
        return real_step(self, *args, **kw)

    monkeypatch.setattr(torch.optim.Adam, "step", spy_step)
    ds = build_samples(toy_records)
    tc = TrainConfig(epochs=4, batch_size=8, lr=0.01, lr_schedule="one_cycle", val_fraction=0, progress=False)
    train_network(ds, network_config("thesis", hidden_channels=8), tc)
    peak = int(np.argmax(seen))
    assert len(seen) >= 8 and seen[0] == pytest.approx(0.01 / 25) and 0.8 * 0.01 < seen[peak] <= 0.01
    assert np.all(np.diff(seen[:peak + 1]) > 0) and np.all(np.diff(seen[peak:]) < 0) and seen[-1] < 0.1 * 0.01
    seen.clear()
    train_network(ds, network_config("thesis", hidden_channels=8), dataclasses.replace(tc, lr_schedule="constant"))
    assert set(seen) == {0.01}


def test_train_bc_seeding(toy_records):
    tc = TrainConfig(epochs=3, batch_size=8, progress=False, val_fraction=0.25, patience=1)
    net = network_config("thesis", hidden_channels=16)
    p1 = agents.train_bc(toy_records, network=net, train=tc, seed=1, validity=TINY_VALIDITY)
    p2 = agents.train_bc(toy_records, network=net, train=dataclasses.replace(tc, seed=1), validity=TINY_VALIDITY)
    p3 = agents.train_bc(toy_records, network=net, train=tc, seed=2, validity=TINY_VALIDITY)
    assert isinstance(p1, agents.BCPolicy)
    for a, b in ((p1.model, p2.model), (p1.validity, p2.validity)):
        sa, sb = a.state_dict(), b.state_dict()
        assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(v, p3.model.state_dict()[k]) for k, v in p1.model.state_dict().items())
    assert not all(torch.equal(v, p3.validity.state_dict()[k]) for k, v in p1.validity.state_dict().items())
    info = p1.train_info
    assert info["train_config"]["seed"] == 1 and info["num_val_samples"] > 0
    assert "val_loss" in info["history"][0]
    assert agents.train_bc(toy_records, network=net, train=tc, epochs=2, validity=False).train_info[
        "train_config"]["epochs"] == 2


def test_training_leaves_the_global_rng_alone(toy_records):
    state = torch.random.get_rng_state()
    agents.train_bc(toy_records, network=network_config("relational", hidden_channels=8), train=QUIET,
                    validity=TINY_VALIDITY)
    assert torch.equal(torch.random.get_rng_state(), state)
    fit_validity_model(toy_records, TINY_VALIDITY, seed=3)
    assert torch.equal(torch.random.get_rng_state(), state)


def test_training_restores_the_thread_count(toy_records):
    before = torch.get_num_threads()
    agents.train_bc(toy_records, network=network_config("thesis", hidden_channels=8), validity=TINY_VALIDITY,
                    train=dataclasses.replace(QUIET, num_threads=before + 1))
    after = torch.get_num_threads()
    torch.set_num_threads(before)  # keep the rest of the session on its thread count either way
    assert after == before


def test_training_runs_on_one_torch_thread_by_default(toy_records, monkeypatch):
    # issue 23: with torch's default (a thread per core) training ran 10x slower on a shared 2-core machine;
    # TrainConfig.num_threads=1 by default, None leaves the caller's setting
    seen, fit_threads = [], []
    real_loss, real_fit = agents.train.bc_loss, agents.train.fit_validity_model

    def spy_loss(*args, **kw):
        seen.append(torch.get_num_threads())
        return real_loss(*args, **kw)

    def spy_fit(records, config, **kw):
        fit_threads.append(kw["num_threads"])
        return real_fit(records, config, **kw)

    monkeypatch.setattr(agents.train, "bc_loss", spy_loss)
    monkeypatch.setattr(agents.train, "fit_validity_model", spy_fit)
    net = network_config("thesis", hidden_channels=8)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        agents.train_bc(toy_records, network=net, train=QUIET, validity=TINY_VALIDITY)
        ones = sorted(set(seen))
        seen.clear()
        agents.train_bc(toy_records, network=net, train=dataclasses.replace(QUIET, num_threads=None),
                        validity=TINY_VALIDITY)
        after = torch.get_num_threads()
    finally:
        torch.set_num_threads(before)
    assert TrainConfig().num_threads == 1 and ones == [1] and fit_threads == [1, None]
    assert sorted(set(seen)) == [2] and after == 2


def test_train_bc_defaults_are_the_measured_best(toy_records, monkeypatch):
    """``train_bc(records)`` with no options: the relational network, TrainConfig() and a validity model
    with ValidityModelConfig() defaults, planning with head "validity" at 0.5. The spies record what
    train_bc asks for and then run a tiny budget (the real defaults take minutes)."""
    asked = {}
    real_train, real_fit = agents.train.train_network, agents.train.fit_validity_model

    def spy_train(samples, network, train, val=None):
        asked["network"], asked["train"] = network, train
        return real_train(samples, network, dataclasses.replace(train, epochs=1, progress=False), val)

    def spy_fit(records, config, **kw):
        asked["validity"], asked["fit_kw"] = config, kw
        return real_fit(records, TINY_VALIDITY, **{**kw, "progress": False})

    monkeypatch.setattr(agents.train, "train_network", spy_train)
    monkeypatch.setattr(agents.train, "fit_validity_model", spy_fit)
    pol = agents.train_bc(toy_records)
    assert asked["network"] == network_config("relational") and asked["train"] == TrainConfig()
    assert asked["validity"] == ValidityModelConfig() and asked["fit_kw"]["seed"] == TrainConfig().seed
    assert pol.config.variant == "relational" and pol.model.num_parameters() == 203_309
    assert isinstance(pol.validity, ValidityModel)
    assert (pol.head, pol.threshold) == ("validity", 0.5) == ("validity", head_spec("validity").default_threshold)
    assert pol.train_info["variant"] == "relational" and pol.robot.name == "iiwa7"


def test_the_thesis_reproduction(toy_records):
    pol = agents.train_bc(toy_records, network="thesis", validity=False, train=QUIET)
    assert pol.model.num_parameters() == 51_701 and pol.config.variant == "thesis"
    assert pol.validity is None and (pol.head, pol.threshold) == ("network", 0.5)


def test_the_thesis_variant_trains_with_the_thesis_budget_unless_told(toy_records):
    thesis = agents.TrainConfig.thesis()
    assert (thesis.epochs, thesis.lr, thesis.lr_schedule) == (33, 0.002182, "constant")
    assert agents.TrainConfig.thesis(epochs=2, seed=3).to_dict() == {**thesis.to_dict(), "epochs": 2, "seed": 3}
    assert agents.TrainConfig().lr_schedule == "one_cycle"  # the library default is not the thesis's
    pol = agents.train_bc(toy_records, network="thesis", validity=False, epochs=1, progress=False)
    assert pol.train_info["train_config"] == {**thesis.to_dict(), "epochs": 1, "progress": False}
    pol = agents.train_bc(toy_records, network="thesis", validity=False, train=QUIET)  # an explicit config wins
    assert pol.train_info["train_config"] == QUIET.to_dict()
    long_fit = agents.ValidityModelConfig.long_fit(min_steps=10)
    assert (long_fit.epochs, long_fit.min_steps, long_fit.lr) == (10, 10, 2e-3)


def test_train_bc_options(toy_records):
    net = network_config("thesis", hidden_channels=8)
    pol = agents.train_bc(toy_records, network=net, train=QUIET, validity=TINY_VALIDITY,
                          search=agents.SearchConfig(head="network_min_validity", max_sequences=7))
    assert (pol.head, pol.threshold, pol.search.max_sequences) == ("network_min_validity", 0.05, 7)
    assert pol.train_info["validity_model"]["num_pair_samples"] > 0
    a = toy_records[0].assembly
    np.testing.assert_allclose(pol.probabilities(a, [0], head="validity"),
                               pol.validity.valid_probabilities(a, [0]))
    with pytest.raises(ValueError, match="StateDataset"):
        agents.train_bc(build_samples(toy_records), network=net, train=QUIET)  # validity needs the records
    samples_only = agents.train_bc(build_samples(toy_records), network=net, train=QUIET, validity=False)
    assert samples_only.head == "network"
    with pytest.raises(ValueError, match=r"^train_bc: unknown option 'hidden_channels'; the options are the fields "
                                         r"of TrainConfig: epochs, "):
        agents.train_bc(toy_records, hidden_channels=8)  # changes are TrainConfig fields; networks by config
    with pytest.raises(TypeError, match="NetworkConfig"):
        agents.train_bc(toy_records, network={"hidden_channels": 8})
    with pytest.raises(ValueError, match="variant"):
        agents.train_bc(toy_records, network="improved")
    with pytest.raises(ValueError, match="no training samples"):
        agents.train_bc([r for r in toy_records if not r.feasible], network=net, train=QUIET, validity=False)


def test_train_config_validation():
    for bad in ({"epochs": 0}, {"lr": 0.0}, {"val_fraction": 1.0}, {"patience": 0}, {"num_threads": 0},
                {"lr_schedule": "cosine"}):
        with pytest.raises(ValueError):
            TrainConfig(**bad)
    for removed in ("weight_decay", "min_delta", "max_seconds", "negatives"):
        with pytest.raises(TypeError):
            TrainConfig(**{removed: None})


def test_split_is_by_assembly(toy_records):
    ds = build_samples(toy_records)
    tr, va = split_assemblies(ds, 0.5, seed=0)
    assert tr.num_assemblies + va.num_assemblies == ds.num_assemblies and va.num_assemblies >= 1
    assert len(tr) + len(va) == len(ds)
    train_asm = {id(a) for a in tr.assemblies}
    assert not train_asm & {id(a) for a in va.assemblies}
    again, _ = split_assemblies(ds, 0.5, seed=0)
    assert [id(a) for a in again.assemblies] == [id(a) for a in tr.assemblies]
    same, none = split_assemblies(ds, 0.0, seed=0)
    assert same is ds and none is None


def test_train_bc_shows_progress_on_stderr_unless_told_not_to(toy_records, capsys):
    # issue 18: long work shows a progress bar by default (stderr), and progress=False keeps it silent
    net = network_config("thesis", hidden_channels=8)
    shown = agents.train_bc(toy_records, network=net, train=TrainConfig(epochs=2), validity=TINY_VALIDITY)
    out, err = capsys.readouterr()
    assert out == ""
    for bar in ("build_samples", "train_bc", "validity features", "fit_validity_model"):
        assert f"{bar}: " in err, bar
    assert "state" in err and "epoch=2/2" in err  # the bar counts training states, epoch after epoch
    quiet = agents.train_bc(toy_records, network=net, train=TrainConfig(epochs=2, progress=False),
                            validity=TINY_VALIDITY)
    assert capsys.readouterr() == ("", "")
    for a, b in ((shown.model, quiet.model), (shown.validity, quiet.validity)):  # the bars change no result
        assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True))
