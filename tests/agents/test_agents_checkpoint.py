"""Checkpoints: round trip, errors, and checkpoints written before the rename (issue 9)."""

import collections
import dataclasses
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

import agents
from agents import BCPolicy, SearchConfig, TrainConfig, cli, network_config
from agents.checkpoint import CheckpointError, check_output_file, load_checkpoint, save_checkpoint
from agents.errors import EXIT_CHECKPOINT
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
    changed = BCPolicy.load(path, max_sequences=2, use_action_mask=True)  # changes of the stored search
    assert changed.search == dataclasses.replace(pol.search, max_sequences=2) and changed.use_action_mask
    assert changed.mode == "plan"
    with pytest.raises(ValueError, match=r"^BCPolicy.load: unknown option 'max_seq' \(did you mean "
                                         r"'max_sequences'\?\)"):
        BCPolicy.load(tmp_path / "missing.pt", max_seq=2)  # refused before the file is read


def test_checkpoint_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        BCPolicy.load(tmp_path / "missing.pt")
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="corrupt.pt"):
        BCPolicy.load(bad)
    other = tmp_path / "other.pt"
    torch.save({"format": "something.else"}, other)
    with pytest.raises(ValueError, match="not an asp_gym.bc checkpoint"):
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
def _old_network_config(new_cfg) -> dict:
    """``new_cfg`` with the feature options of the pre-refactor GANConfig.to_dict()."""
    d = new_cfg.to_dict()
    feats = d["features"]
    d["features"] = {"pe_dim": feats["pe_dim"], "pe_mode": feats["pe_mode"], "type_encoding": "scalar",
                     "permute_parts": feats["permute_parts"], "permute_surfaces": feats["permute_surfaces"],
                     "workspace": feats["workspace"], "relation_scale": 1.0, "contact": feats["contact"]}
    return d


def _old_payload(model, policy: dict, validity: ValidityModel | None = None) -> dict:
    meta = {"policy": policy, "train_info": {"history": [{"epoch": 1, "train_loss": 0.5}]}}
    if validity is not None:  # the old ValidityModelConfig had three fields and no robot
        cfg = validity.config
        meta["validity_model"] = {"config": {"hidden": cfg.hidden, "layers": cfg.layers,
                                             "max_opening_mm": cfg.max_opening_mm},
                                  "state_dict": {k: v.clone() for k, v in validity.state_dict().items()}}
    return {"format": "asp_gym.bc", "version": 1, "config": _old_network_config(model.config),
            "state_dict": {k: v.clone() for k, v in model.state_dict().items()},
            "versions": {"torch": "2.5.0", "asp_gym": "0.1.0"}, "meta": meta}


@pytest.mark.parametrize("new_variant,old_head,new_head", [
    ("thesis", "expert", "network"),
    ("relational", "valid", "validity"),
    ("relational", "min", "validity"),
])
def test_pre_rename_checkpoints_load(tmp_path, toy_records, new_variant, old_head, new_head):
    """The old head names (never released) are not read: such a checkpoint plans with its default head."""
    torch.manual_seed(0)
    model = GraphAssemblyNetwork(network_config(new_variant))  # the named size, so the variant is recognised
    vm = None if old_head == "expert" else ValidityModel(ValidityModelConfig(hidden=16, layers=1))
    policy = {"threshold": 0.4, "mode": "greedy", "use_action_mask": True, "head": old_head}
    path = tmp_path / f"old_{new_variant}_{old_head}.pt"
    torch.save(_old_payload(model, policy, vm), path)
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
    payload = _old_payload(model, {"threshold": 0.5, "head": "expert"})
    payload["config"]["features"]["type_encoding"] = "onehot"
    torch.save(payload, tmp_path / "onehot.pt")
    with pytest.raises(ValueError, match="type_encoding"):
        BCPolicy.load(tmp_path / "onehot.pt")


@pytest.mark.parametrize("name", ["original", "improved"])
def test_a_stored_config_with_a_variant_name_is_refused(tmp_path, name):
    # issue 18: the variant names "original" / "improved" were never released; their compatibility code is gone
    from agents.checkpoint import CheckpointError

    model = GraphAssemblyNetwork(network_config("thesis", hidden_channels=8))
    payload = _old_payload(model, {"threshold": 0.5, "head": "network"})
    payload["config"]["variant"] = name
    torch.save(payload, tmp_path / f"{name}.pt")
    with pytest.raises(CheckpointError, match=rf"{name}\.pt: incompatible asp_gym\.bc checkpoint .*unknown "
                                              r"NetworkConfig field\(s\) \['variant'\]"):
        BCPolicy.load(tmp_path / f"{name}.pt")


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
        # a config that would build a network of ~10^12 parameters: refused by the size guard, unbuilt
        "huge": (dict(payload, config=dict(payload["config"], hidden_channels=10 ** 6)),
                 r"NetworkConfig\(hidden_channels=1000000, .*above the size guard"),
        "deep": (dict(payload, config=dict(payload["config"], surface_blocks=10 ** 4)),
                 r"40,005 layers is above the size guard"),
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


def test_no_checkpoint_is_saved_inside_a_dataset(offset_policy, offset_dataset_dir, tmp_path):
    """BCPolicy.save (and every writer through agents.checkpoint.check_output_file) refuses a path inside
    an expert dataset directory even when no caller named the dataset as an input."""
    import shutil

    import experts
    from asp_gym.errors import OutputPathError

    data = shutil.copytree(offset_dataset_dir, tmp_path / "d")
    names = sorted(p.name for p in data.iterdir())
    for target in (data / "manifest.json", data / "model.pt", data / "sub" / "model.pt"):
        with pytest.raises(OutputPathError, match=r"inside the input directory .*/d and could damage it"):
            offset_policy.save(target)
    assert sorted(p.name for p in data.iterdir()) == names
    assert experts.load_dataset(data).robot.name == "iiwa7_offset"
    assert offset_policy.save(tmp_path / "model.pt").is_file()  # next to the dataset is fine


class _NotPlainData:
    """A class a pickled checkpoint could name: refused by the safe loader."""


def _unreadable_files(tmp_path: Path) -> dict[str, Path]:
    torch.save({"format": "asp_gym.bc", "version": 1, "x": torch.zeros(3)}, tmp_path / "whole.pt")
    whole = (tmp_path / "whole.pt").read_bytes()
    files = {"empty": b"", "truncated": whole[: len(whole) // 2],
             "legacy pickle": pickle.dumps(collections.OrderedDict(a=1), protocol=4)}
    paths = {}
    for name, data in files.items():
        paths[name] = tmp_path / f"{name.replace(' ', '_')}.pt"
        paths[name].write_bytes(data)
    paths["pickled object"] = tmp_path / "object.pt"
    torch.save({"format": "asp_gym.bc", "version": 1, "meta": _NotPlainData()}, paths["pickled object"])
    return paths


@pytest.mark.parametrize("kind", ["empty", "truncated", "legacy pickle", "pickled object"])
def test_an_unreadable_checkpoint_is_one_line_that_never_advises_unsafe_loading(tmp_path, capsys, kind):
    # issue 19 item 11: the message quoted PyTorch's advice to retry with weights_only=False
    path = _unreadable_files(tmp_path)[kind]
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(path)
    text = str(exc.value)
    assert text.startswith(f"{path}: not a readable asp_gym.bc checkpoint: ") and "\n" not in text
    assert "weights_only" not in text and "trust" not in text.lower() and "\x1b" not in text
    expected = {"empty": "empty or truncated", "truncated": "truncated or corrupt",
                "legacy pickle": "pickled objects", "pickled object": "_NotPlainData"}[kind]
    assert expected in text
    assert cli.main(["evaluate", str(path), "--episodes", "1"]) == EXIT_CHECKPOINT  # no warning line either
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("asp-gym evaluate: error: ") and "weights_only" not in err
