"""Checkpoints: round trip, errors, and checkpoints written before the rename (issue 9)."""

from pathlib import Path

import numpy as np
import pytest
import torch

import agents
from agents import BCPolicy, SearchConfig, TrainConfig, network_config
from agents.checkpoint import check_output_file, save_checkpoint
from agents.model import GraphAssemblyNetwork
from agents.validity_model import ValidityModel, ValidityModelConfig


def test_checkpoint_round_trip(tmp_path, toy_records):
    pol = agents.train_bc(toy_records, network=network_config("relational", hidden_channels=16),
                          train=TrainConfig(epochs=1, progress=False), validity=False,
                          search=SearchConfig(threshold=0.3, max_sequences=5, fallback_thresholds=(0.1,)))
    path = pol.save(tmp_path / "sub" / "bc.pt", meta={"dataset": "toy"})
    assert path == tmp_path / "sub" / "bc.pt" and not list(path.parent.glob("*.tmp"))
    back = BCPolicy.load(path)
    assert back.config == pol.config and back.search == pol.search and back.robot == pol.robot
    assert back.search.fallback_thresholds == (0.1,)
    a = toy_records[2].assembly
    np.testing.assert_allclose(back.probabilities(a, [0, 1, 3]), pol.probabilities(a, [0, 1, 3]))
    assert back.train_info["history"] == pol.train_info["history"]
    payload = torch.load(path, weights_only=True)
    assert payload["format"] == "asp_gym.bc" and payload["version"] == 1
    assert {"torch", "torch_geometric", "asp_gym"} <= set(payload["versions"])
    assert payload["meta"]["dataset"] == "toy" and payload["meta"]["robot"]["name"] == "iiwa7"
    assert payload["meta"]["search"]["head"] == "network" and payload["meta"]["search"]["threshold"] == 0.3
    override = BCPolicy.load(path, search=SearchConfig(threshold=0.9), mode="greedy")
    assert (override.threshold, override.mode) == (0.9, "greedy")


def test_checkpoint_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        BCPolicy.load(tmp_path / "missing.pt")
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="corrupt.pt"):
        BCPolicy.load(bad)
    other = tmp_path / "other.pt"
    torch.save({"format": "something.else"}, other)
    with pytest.raises(ValueError, match="not a asp_gym.bc checkpoint"):
        BCPolicy.load(other)
    m = GraphAssemblyNetwork(network_config("thesis", hidden_channels=8))
    path = save_checkpoint(tmp_path / "ok.pt", m)
    payload = torch.load(path, weights_only=True)
    payload["config"]["hidden_channels"] = 9  # weights no longer fit
    torch.save(payload, tmp_path / "incompatible.pt")
    with pytest.raises(ValueError, match="incompatible"):
        BCPolicy.load(tmp_path / "incompatible.pt")
    payload["version"] = 99
    torch.save(payload, tmp_path / "future.pt")
    with pytest.raises(ValueError, match="version"):
        BCPolicy.load(tmp_path / "future.pt")


def test_saving_checks_the_path_first(tmp_path):
    pol = BCPolicy(GraphAssemblyNetwork(network_config("thesis", hidden_channels=8)))
    with pytest.raises(ValueError, match="is a directory"):
        pol.save(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ValueError, match="is a file"):
        pol.save(blocker / "m.pt")
    with pytest.raises(ValueError, match="is a directory"):
        check_output_file(tmp_path, "checkpoint")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # nothing written


# --------------------------------------------------------------------------- checkpoints before the rename
def _old_network_config(new_cfg, variant: str) -> dict:
    """``new_cfg`` as the pre-rename GANConfig.to_dict() wrote it."""
    d = new_cfg.to_dict()
    d.update(variant=variant, relation_layers=None, state_blocks=None)
    feats = d["features"]
    d["features"] = {"pe_dim": feats["pe_dim"], "pe_mode": feats["pe_mode"], "type_encoding": "scalar",
                     "permute_parts": feats["permute_parts"], "permute_surfaces": feats["permute_surfaces"],
                     "workspace": feats["workspace"], "relation_scale": 1.0, "contact": feats["contact"]}
    return d


def _old_payload(model, variant: str, policy: dict, validity: ValidityModel | None = None) -> dict:
    meta = {"policy": policy, "train_info": {"history": [{"epoch": 1, "train_loss": 0.5}]}}
    if validity is not None:  # the old ValidityModelConfig had three fields and no robot
        cfg = validity.config
        meta["validity_model"] = {"config": {"hidden": cfg.hidden, "layers": cfg.layers,
                                             "max_opening_mm": cfg.max_opening_mm},
                                  "state_dict": {k: v.clone() for k, v in validity.state_dict().items()}}
    return {"format": "asp_gym.bc", "version": 1, "config": _old_network_config(model.config, variant),
            "state_dict": {k: v.clone() for k, v in model.state_dict().items()},
            "versions": {"torch": "2.5.0", "asp_gym": "0.1.0"}, "meta": meta}


@pytest.mark.parametrize("old_variant,new_variant,old_head,new_head", [
    ("original", "thesis", "expert", "network"),
    ("improved", "relational", "valid", "validity"),
])
def test_pre_rename_checkpoints_load(tmp_path, toy_records, old_variant, new_variant, old_head, new_head):
    """The old head names (never released) are not read: such a checkpoint plans with its default head."""
    torch.manual_seed(0)
    model = GraphAssemblyNetwork(network_config(new_variant))  # the named size, so the variant is recognised
    vm = None if old_head == "expert" else ValidityModel(ValidityModelConfig(hidden=16, layers=1))
    policy = {"threshold": 0.4, "mode": "greedy", "use_action_mask": True, "head": old_head}
    path = tmp_path / f"old_{old_variant}_{old_head}.pt"
    torch.save(_old_payload(model, old_variant, policy, vm), path)
    back = BCPolicy.load(path)
    assert back.config == model.config and back.config.variant == new_variant
    assert (back.head, back.threshold, back.mode, back.use_action_mask) == (new_head, 0.5, "greedy", True)
    assert back.robot.name == "iiwa7"  # checkpoints without a robot are for the default robot
    assert back.train_info["history"][0]["train_loss"] == 0.5
    a = toy_records[3].assembly
    expected = BCPolicy(model, validity=vm, search=SearchConfig(head=new_head)).probabilities(a, [0, 1, 6])
    np.testing.assert_allclose(back.probabilities(a, [0, 1, 6]), expected, atol=1e-6)
    if vm is not None:
        assert back.validity.robot.name == "iiwa7" and back.validity.config.hidden == 16


def test_pre_rename_checkpoint_with_a_removed_feature_option_is_refused(tmp_path):
    model = GraphAssemblyNetwork(network_config("thesis", hidden_channels=8))
    payload = _old_payload(model, "original", {"threshold": 0.5, "head": "expert"})
    payload["config"]["features"]["type_encoding"] = "onehot"
    torch.save(payload, tmp_path / "onehot.pt")
    with pytest.raises(ValueError, match="type_encoding"):
        BCPolicy.load(tmp_path / "onehot.pt")


# --------------------------------------------------------------------------- issue 10: hostile checkpoints
def test_hostile_checkpoints_are_checkpoint_errors(tmp_path):
    from agents.checkpoint import CheckpointError, CheckpointNotFoundError, load_checkpoint

    m = GraphAssemblyNetwork(network_config("thesis", hidden_channels=8))
    path = save_checkpoint(tmp_path / "ok.pt", m)
    payload = torch.load(path, weights_only=True)
    with pytest.raises(CheckpointNotFoundError) as exc:
        load_checkpoint(tmp_path / "missing.pt")
    assert isinstance(exc.value, FileNotFoundError) and exc.value.exit_code == 5
    with pytest.raises(CheckpointError, match="is a directory"):
        load_checkpoint(tmp_path)
    cases = {
        # a config that would build a network of ~10^12 parameters: refused from the shapes alone
        "huge": (dict(payload, config=dict(payload["config"], hidden_channels=10 ** 6)), "do not fit the config"),
        "deep": (dict(payload, config=dict(payload["config"], surface_blocks=10 ** 4)),
                 "asks for 10000 surface_blocks but the file holds only"),
        "meta": (dict(payload, meta=[1, 2]), "field 'meta': a list"),
        "policy": (dict(payload, meta={"policy": "greedy"}), "field 'meta.policy': a str"),
        "version": (dict(payload, version=True), "unsupported checkpoint version True"),
        "weights": (dict(payload, state_dict=[1]), "state_dict is a list"),
    }
    for name, (bad, match) in cases.items():
        torch.save(bad, tmp_path / f"{name}.pt")
        with pytest.raises(CheckpointError, match=match):
            load_checkpoint(tmp_path / f"{name}.pt")


def test_a_checkpoint_whose_validity_model_is_mangled_is_a_checkpoint_error(tmp_path):
    from agents.checkpoint import CheckpointError

    vm = ValidityModel(ValidityModelConfig(hidden=8))
    path = BCPolicy(GraphAssemblyNetwork(network_config("thesis", hidden_channels=8)), validity=vm).save(tmp_path / "p.pt")
    payload = torch.load(path, weights_only=True)
    for bad in ("a string", {"config": "a string"}, {"config": {"hidden": "wide"}}):
        payload["meta"]["validity_model"] = bad
        torch.save(payload, tmp_path / "bad.pt")
        with pytest.raises(CheckpointError, match=r"bad\.pt: "):
            BCPolicy.load(tmp_path / "bad.pt")


def test_a_failed_save_leaves_the_old_checkpoint(tmp_path, monkeypatch):
    m = GraphAssemblyNetwork(network_config("thesis", hidden_channels=8))
    path = save_checkpoint(tmp_path / "m.pt", m)
    old = path.read_bytes()

    def disk_full(obj, f, *args, **kwargs):
        Path(f).write_bytes(b"partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", disk_full)
    with pytest.raises(OSError, match="No space left"):
        save_checkpoint(path, m)
    assert path.read_bytes() == old and sorted(p.name for p in tmp_path.iterdir()) == ["m.pt"]
