"""``asp-gym rl train|evaluate``: output paths checked before any work, a tiny run end to end."""

from __future__ import annotations

import json
import shutil

import pytest

import agents
import agents.rl.train
import experts
from agents import cli
from agents.rl import RLPolicy
from asp_gym.errors import EXIT_OUTPUT, OutputPathError

TINY = ["--total-timesteps", "32", "--n-envs", "2", "--n-steps", "16", "--batch-size", "16", "--n-epochs", "1",
        "--eval-every", "0", "--eval-episodes", "none", "--no-progress"]


def test_rl_train_refuses_a_bad_out_path_before_any_work(tiny_dataset_dir, tmp_path, monkeypatch, capsys):
    def unreachable(*args, **kwargs):
        raise AssertionError("rl train did work before checking --out")

    monkeypatch.setattr(agents.rl.train, "train_rl", unreachable)
    out = tmp_path / "runs"
    out.mkdir()
    assert cli.main(["rl", "train", str(tiny_dataset_dir), "--out", str(out), *TINY]) == EXIT_OUTPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("asp-gym rl: error: ") and "is a directory" in err
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("extractor", ["mlp", "graph"])
def test_rl_train_then_evaluate(tiny_dataset_dir, tmp_path, capsys, extractor):
    path = tmp_path / "rl.pt"
    assert cli.main(["rl", "train", str(tiny_dataset_dir), "--out", str(path), "--extractor", extractor,
                     "--held-out", "0.2", *TINY]) == 0
    out = capsys.readouterr().out
    assert "trained maskable_ppo" in out and "held-out greedy success" in out and str(path) in out
    pol = RLPolicy.load(path)
    assert pol.algo == "maskable_ppo" and pol.config.extractor == extractor
    assert cli.main(["rl", "evaluate", str(path), "--dataset", str(tiny_dataset_dir), "--held-out", "0.2",
                     "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["episodes"] == pol.train_info["final_eval"]["episodes"]
    assert res["success_rate"] == pol.train_info["final_eval"]["success_rate"]  # the same held-out split
    assert res["invalid_rate"] == 0.0  # MaskablePPO acts among the valid actions
    if extractor == "mlp":
        assert cli.main(["rl", "evaluate", str(path), "--dataset", str(tiny_dataset_dir), "--held-out", "0.2",
                         "--search", "--time-budget-ms", "20"]) == 0
        assert "success" in capsys.readouterr().out


def test_rl_train_refuses_an_out_inside_its_dataset(tiny_dataset_dir, tmp_path, monkeypatch, capsys):
    data = shutil.copytree(tiny_dataset_dir, tmp_path / "d")
    manifest = (data / "manifest.json").read_bytes()
    monkeypatch.chdir(tmp_path)
    assert cli.main(["rl", "train", "d", "--out", "d/manifest.json", *TINY]) == EXIT_OUTPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "d/manifest.json: the RL policy file would be written inside the input " \
        "directory d" in err
    assert (data / "manifest.json").read_bytes() == manifest and len(experts.load_dataset(data)) == 60


def test_rl_train_never_overwrites_the_bc_checkpoint_it_starts_from(tiny_dataset_dir, tiny_dataset, tmp_path,
                                                                  monkeypatch, capsys):
    bc = agents.train_bc(tiny_dataset.feasible_only(), network=agents.network_config("relational", hidden_channels=16),
                         train=agents.TrainConfig(epochs=1, progress=False), validity=False)
    bc.save(tmp_path / "bc.pt")
    saved = (tmp_path / "bc.pt").read_bytes()
    monkeypatch.chdir(tmp_path)
    for out in ("bc.pt", "./sub/../bc.pt"):
        assert cli.main(["rl", "train", str(tiny_dataset_dir), "--init-from", "bc.pt", "--out", out,
                         "--extractor", "graph", *TINY]) == EXIT_OUTPUT
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "would overwrite the input bc.pt; write it to another path" in err
    assert (tmp_path / "bc.pt").read_bytes() == saved
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bc.pt"]
    # a policy trained from it goes elsewhere; RLPolicy.save refuses a dataset directory as well
    assert cli.main(["rl", "train", str(tiny_dataset_dir), "--init-from", "bc.pt", "--out", "rl.pt",
                     "--extractor", "graph", *TINY]) == 0
    data = shutil.copytree(tiny_dataset_dir, tmp_path / "d")
    with pytest.raises(OutputPathError, match="inside the input directory"):
        RLPolicy.load("rl.pt").save(data / "rl.pt")
    assert not (data / "rl.pt").exists() and (tmp_path / "bc.pt").read_bytes() == saved


def test_rl_train_on_an_all_infeasible_dataset_points_at_include_infeasible(infeasible_dataset_dir, tmp_path,
                                                                            capsys):
    assert cli.main(["rl", "train", str(infeasible_dataset_dir), "--out", str(tmp_path / "m.pt"), *TINY]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "all 4 records are infeasible" in err and "--include-infeasible" in err
    assert not (tmp_path / "m.pt").exists()
