"""Smoke run of benchmarks/rl_schedule_curves.py through its real entry point (``main``), with a tiny budget on a
generated dataset standing in for the cached suite's train and val splits."""

from __future__ import annotations

import json

import pytest


@pytest.mark.slow
def test_quick_run_writes_each_arms_curve_and_reuses_its_jobs(tmp_path, tiny_dataset_dir, monkeypatch):
    import experts
    from benchmarks import rl_schedule_curves as B

    data = experts.load_dataset(tiny_dataset_dir)
    asked = []
    monkeypatch.setattr(experts, "load_suite", lambda name, split, **kw: asked.append((name, split)) or data)
    argv = ["--quick", "--arms", "16x32x2", "8x16x1x4", "--out", str(tmp_path / "out"),
            "--results-dir", str(tmp_path / "res")]
    res = B.main(argv)
    assert asked == [("flat-v0", "train"), ("flat-v0", "val")]
    assert [j["arm"] for j in res["jobs"]] == ["16x32x2", "8x16x1x4"]
    for job, (steps, batch, epochs, envs) in zip(res["jobs"], [(16, 32, 2, 16), (8, 16, 1, 4)], strict=True):
        c = job["config"]
        assert (c["n_steps"], c["batch_size"], c["n_epochs"], c["n_envs"]) == (steps, batch, epochs, envs)
        assert job["curve"][0]["timesteps"] == 0 and job["curve"][-1]["timesteps"] >= 512
        assert all(0.0 <= p["success_rate"] <= 1.0 for p in job["curve"])
    md = (tmp_path / "res" / "rl_schedule_curves_quick.md").read_text()
    assert "do not edit by hand" in md and "| 8x16x1x4 | 0 |" in md
    stored = json.loads((tmp_path / "res" / "rl_schedule_curves_quick.json").read_text())
    assert B.main(argv)["jobs"] == stored["jobs"]  # the second run reads the job files


def test_an_arm_that_is_not_a_schedule_is_refused_in_one_line():
    from benchmarks.rl_schedule_curves import parse_arm

    assert parse_arm("64x512x5") == {"n_steps": 64, "batch_size": 512, "n_epochs": 5, "n_envs": 16}
    for bad in ("64x512", "64x512x5x1x2", "64xbigx5"):
        with pytest.raises(SystemExit, match=r"^--arms: .* is not n_steps x batch_size x n_epochs \[x n_envs\]"):
            parse_arm(bad)
    assert parse_arm("32x512x3x32@small") == {"n_steps": 32, "batch_size": 512, "n_epochs": 3, "n_envs": 32,
                                              "network": "small"}
    with pytest.raises(SystemExit, match=r"^--arms: '32x512x3@tiny': network 'tiny' is not one of \('compact'"):
        parse_arm("32x512x3@tiny")
