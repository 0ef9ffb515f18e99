"""``asp-gym rl train|evaluate``: output paths checked before any work, a tiny run end to end."""

from __future__ import annotations

import json

import pytest

import agents.rl.train
from agents import cli
from agents.rl import RLPolicy
from asp_gym.errors import EXIT_OUTPUT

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


def test_rl_train_on_an_all_infeasible_dataset_points_at_include_infeasible(infeasible_dataset_dir, tmp_path,
                                                                            capsys):
    assert cli.main(["rl", "train", str(infeasible_dataset_dir), "--out", str(tmp_path / "m.pt"), *TINY]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "all 4 records are infeasible" in err and "--include-infeasible" in err
    assert not (tmp_path / "m.pt").exists()
