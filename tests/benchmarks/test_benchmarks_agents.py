"""Smoke runs of the agents benchmark scripts through their real entry points, with tiny budgets."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def run_script(name: str, *args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(ROOT / "benchmarks" / name), *args]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env={"MUJOCO_GL": "egl", "PATH": "/usr/bin:/bin", "PYTHONWARNINGS": "ignore"})
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return proc


def _outputs(out: Path, pngs):
    res = json.loads((out / "results.json").read_text())
    assert (out / "results.md").read_text().strip()
    for p in pngs:
        assert (out / p).stat().st_size > 1000
    return res


@pytest.mark.slow
def test_sequence_prediction_smoke(tiny_dataset_dir, tmp_path):
    out = tmp_path / "sp"
    common = ["--dataset", str(tiny_dataset_dir), "--out", str(out), "--folds", "2", "--epochs", "1",
              "--max-assemblies", "0", "--replay", "env", "--threads", "1", "--validity", "--validity-epochs", "1",
              "--validity-min-steps", "20"]
    first = run_script("sequence_prediction.py", *common, "--only-folds", "1")
    assert "1 of 2 folds not available yet" in first.stdout
    assert (out / "folds" / "fold1.json").exists() and not (out / "folds" / "fold0.json").exists()
    second = run_script("sequence_prediction.py", *common)  # resumes: fold 1 is reused, fold 0 computed
    assert "fold 1: reusing" in second.stdout and "fold 0: reusing" not in second.stdout
    res = _outputs(out, ["pr_curves.png", "p_at_k.png"])
    assert [f["fold"] for f in res["per_fold"]] == [0, 1] and res["by_size"]
    assert all("validated" in f and "learned_min" in f and "learned_valid" in f for f in res["per_fold"])
    assert 0.0 <= res["validity_state_error"][0] <= 1.0
    assert "Learned validity model" in (out / "results.md").read_text()
    assert (out / "model.pt").exists()
    assert sorted(p.name for p in (out / "models").iterdir()) == ["fold0.pt", "fold0_validity.pt", "fold1.pt",
                                                                 "fold1_validity.pt"]
    pt = tmp_path / "pt"  # the planning-time benchmark plans with a stored policy and its validity model
    run_script("planning_time.py", "--checkpoint", str(out / "models" / "fold0_validity.pt"), "--out", str(pt),
               "--sizes", "3", "--per-size", "2", "--time-budget", "0.2")
    assert json.loads((pt / "results.json").read_text())["head"] == "valid"
    # other settings do not reuse the stored folds
    third = run_script("sequence_prediction.py", *common, "--threshold", "0.4", "--report-only")
    assert "2 of 2 folds not available yet" in third.stdout


@pytest.mark.slow
def test_knowledge_transfer_smoke(tiny_dataset_dir, tmp_path):
    out = tmp_path / "kt"
    common = ["--dataset", str(tiny_dataset_dir), "--out", str(out), "--epochs", "1", "--sizes", "3", "4", "5",
              "--one-to-many-sizes", "4", "--max-test-per-size", "4", "--threads", "1", "--validity",
              "--validity-min-steps", "20"]
    first = run_script("knowledge_transfer.py", *common, "--only", "baseline,only_4")
    assert "all_but_3: not run in this process" in first.stdout
    assert sorted(p.name for p in (out / "jobs").iterdir()) == ["baseline.json", "only_4.json"]
    second = run_script("knowledge_transfer.py", *common)
    assert "baseline: reusing" in second.stdout and "only_4: reusing" in second.stdout
    res = _outputs(out, ["many_to_one.png", "one_to_many.png"])
    assert set(res["many_to_one"]) == {"3", "4", "5"} and "4" in res["one_to_many"]
    assert set(res["validity_min"]) == {"baseline", "all_but_3", "all_but_4", "all_but_5", "only_4"}
    assert set(res["validity_valid"]["only_4"]) == {"3", "4", "5"}


@pytest.mark.slow
def test_ablations_smoke(tiny_dataset_dir, tmp_path):
    out = tmp_path / "ab"
    run_script("ablations.py", "--dataset", str(tiny_dataset_dir), "--out", str(out), "--epochs", "1",
               "--pe-size", "3", "--max-test", "6", "--threads", "1", "--variants", "original,improved")
    res = _outputs(out, ["positional_encoding.png", "variants.png"])
    assert len(res["pe"]["results"]) == 7 and set(res["variants"]["results"]) == {"original", "improved"}


@pytest.mark.slow
def test_planning_time_smoke(tiny_dataset_dir, tmp_path):
    out = tmp_path / "pt"
    run_script("planning_time.py", "--dataset", str(tiny_dataset_dir), "--out", str(out), "--epochs", "1",
               "--sizes", "3", "9", "--per-size", "2", "--time-budget", "0.2")
    res = _outputs(out, ["plan_time.png"])
    assert set(res["by_size"]) == {"3", "9"}
