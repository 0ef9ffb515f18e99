"""Smoke runs of benchmarks/sequence_prediction_frames3d.py through its real entry point (``main``), with a tiny
budget on a generated frames3d dataset standing in for the cached suite."""

from __future__ import annotations

import json

import pytest


@pytest.fixture(scope="module")
def frames_data(tmp_path_factory):
    import experts

    path = tmp_path_factory.mktemp("data") / "frames3d"
    experts.generate_dataset(path, 24, level="frames3d", min_parts=3, max_parts=5, workers=1, progress=False,
                             seed=5, shard_size=24)
    return experts.load_dataset(path)


@pytest.fixture
def asked(frames_data, monkeypatch):
    import experts

    calls = []

    def load(name, split, **kw):
        calls.append((name, split))
        return frames_data

    monkeypatch.setattr(experts, "load_suite", load)
    return calls


@pytest.mark.slow
def test_quick_run_writes_every_planner_and_reuses_its_fold_jobs(tmp_path, frames_data, asked, capsys):
    from benchmarks import sequence_prediction_frames3d as B
    from benchmarks.sequence_prediction_frames3d_report import PLANNERS

    argv = ["--quick", "--out", str(tmp_path / "out"), "--results-dir", str(tmp_path / "res")]
    B.main(argv)
    assert asked == [("frames3d-v0", "train"), ("frames3d-v0", "test-large")]
    res = json.loads((tmp_path / "res" / "sequence_prediction_frames3d_quick.json").read_text())
    used = sum(r.feasible for r in frames_data)
    assert res["num_used"] == used and len(res["folds"]) == 2
    agg = res["aggregate"]
    main_rows = set(PLANNERS) - {"setdep_learned"}
    assert set(agg["cv"]) == main_rows and set(agg["transfer"]) == main_rows
    for a in agg["cv"].values():
        assert a["replay"]["trials"] == used and 0.0 <= a["replay"]["rate"] <= 1.0
        lo, hi = a["replay"]["ci95"]
        assert lo <= a["replay"]["rate"] <= hi
        assert sum(a["failures"].values()) == used - a["replay"]["successes"]
    assert all(a["replay"]["trials"] == min(6, used) for a in agg["transfer"].values())  # one seed in --quick
    md = (tmp_path / "res" / "sequence_prediction_frames3d_quick.md").read_text()
    assert "do not edit by hand" in md and "GIVEN: the stability rule" in md
    capsys.readouterr()
    B.main([*argv, "--report-only"])
    assert "fold1: reusing" in capsys.readouterr().out
    again = json.loads((tmp_path / "res" / "sequence_prediction_frames3d_quick.json").read_text())
    assert again["aggregate"] == agg


@pytest.mark.slow
def test_quick_learned_stability_run_compares_three_compositions_of_one_fit(tmp_path, frames_data, asked):
    from benchmarks import sequence_prediction_frames3d as B

    B.main(["--quick", "--learned-stability", "--name", "learned", "--out", str(tmp_path / "out"),
            "--results-dir", str(tmp_path / "res")])
    res = json.loads((tmp_path / "res" / "sequence_prediction_frames3d_learned.json").read_text())
    assert set(res["aggregate"]["cv"]) == {"pairwise", "setdep", "setdep_learned"}
    assert all(set(f["validity_errors"]) == {"none", "rule", "learned"} for f in res["folds"])
    assert "learned: holder-blocking per (part, grasp, held part) and the stability rule" in \
        (tmp_path / "res" / "sequence_prediction_frames3d_learned.md").read_text()


@pytest.mark.slow
def test_quick_transfer_run_with_the_whole_training_split(tmp_path, frames_data, asked):
    from benchmarks import transfer_frames3d as T

    T.main(["--quick", "--out", str(tmp_path / "out"), "--results-dir", str(tmp_path / "res")])
    assert asked == [("frames3d-v0", "train"), ("frames3d-v0", "test-large")]
    res = json.loads((tmp_path / "res" / "transfer_frames3d_quick.json").read_text())
    agg = res["aggregate"]
    assert set(agg) == {"pairwise", "setdep"} and res["train_records"] == 24
    feasible = sum(r.feasible for r in frames_data)
    assert all(a["replay"]["trials"] == min(6, feasible) and len(a["per_seed"]) == 1 for a in agg.values())


@pytest.mark.slow
def test_quick_transfer_run_with_a_learned_stability_rule_adds_its_planner(tmp_path, frames_data, asked):
    from benchmarks import transfer_frames3d as T

    T.main(["--quick", "--learned-stability", "--name", "learned", "--out", str(tmp_path / "out"),
            "--results-dir", str(tmp_path / "res")])
    res = json.loads((tmp_path / "res" / "transfer_frames3d_learned.json").read_text())
    assert set(res["aggregate"]) == {"pairwise", "setdep", "setdep_learned"}
    assert set(res["given"]) == {"pairwise", "setdep", "setdep_learned"}
    jobs = sorted(p.name for p in (tmp_path / "out" / "jobs").iterdir())
    assert jobs == ["learned_seed0.json"]  # never the default run's cached job seed0
