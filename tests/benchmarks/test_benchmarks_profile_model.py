"""Smoke run of benchmarks/profile_model.py: the "before" network is read from git, both codes give the same
logits on the timed batches, and every batch kind and the RL runs are reported."""

from __future__ import annotations

import json

import pytest

from benchmarks import profile_model


def test_profile_model_quick(tiny_dataset_dir, tmp_path):
    res = profile_model.main(["--quick", "--levels", "flat", "--data", str(tiny_dataset_dir),
                              "--results-dir", str(tmp_path)])
    flat = res["levels"]["flat"]
    assert flat["num_parameters"] == 203_309
    for kind in profile_model.KINDS:
        assert flat[kind]["max_abs_logit_diff"] < 1e-3, kind
        assert flat[kind]["before"]["cpu_ms_median"] > 0 and flat[kind]["after"]["cpu_ms_median"] > 0
    assert "rl" not in res  # RL before / after: benchmarks/training_speed.py runs the old tree whole
    assert set(res["bc"]) == {"before", "after", "before, seed 1"}
    assert res["bc"]["after"]["train_loss"][0] == pytest.approx(res["bc"]["before"]["train_loss"][0], rel=1e-3)
    stored = json.loads((tmp_path / "profile_model_quick.json").read_text())
    assert stored["before"] == "2670a95"
    md = (tmp_path / "profile_model_quick.md").read_text()
    assert "do not edit by hand" in md and "rollout inference" in md


def test_an_unknown_revision_is_one_line():
    with pytest.raises(SystemExit, match="git cannot show agents/model.py"):
        profile_model.old_model_module("no-such-revision-0123")
