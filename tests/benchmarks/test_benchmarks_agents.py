"""Smoke runs of the agents benchmark scripts through their real entry points, with tiny budgets.

Every run passes ``--results-dir`` into the test's temporary directory, so the committed result files in
``benchmarks/results/`` are never overwritten. The checks compare the result JSON with what the Markdown
says (folds, planners, presets).
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

SP_PLANNERS = {
    "relational network, head network",
    "relational network, head network, pruned by the simulator's validity table",
    "relational network + learned validity model (head network_min_validity)",
    "learned validity model alone (head validity)",
}
KT_PLANNERS = {
    "relational network, head network",
    "relational network + learned validity model (head network_min_validity)",
    "learned validity model alone (head validity)",
}
PRESET_IDS = ["thesis", "thesis_sb1", "thesis_sb3", "thesis_ln", "thesis_ws", "thesis_cws", "thesis_sb1_ln",
              "thesis_sb1_ln_ws", "relational_thesis_inputs", "relational"]


def run_script(name: str, *args: str, ok: bool = True) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", f"benchmarks.{name}", *args]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env={"MUJOCO_GL": "egl", "PATH": "/usr/bin:/bin", "PYTHONWARNINGS": "ignore"})
    if ok:
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return proc


def _results(results_dir: Path, name: str, pngs) -> tuple[dict, str]:
    """The result JSON and Markdown of ``name`` (and its PNGs exist); the JSON stays small."""
    path = results_dir / f"{name}.json"
    assert path.stat().st_size < 300_000
    res = json.loads(path.read_text())
    md = (results_dir / f"{name}.md").read_text()
    assert res["benchmark"] == name and "--results-dir" not in res["command"]
    for p in pngs:
        assert (results_dir / f"{name}_{p}").stat().st_size > 1000
    return res, md


def _as_pre_refactor_checkpoint(src: Path, dst: Path) -> None:
    """Rewrite a checkpoint in the format of the code before the agents refactor: the GANConfig's feature
    options, the head named ``"expert"`` in ``meta["policy"]``, no search config, robot or split."""
    import torch

    payload = torch.load(src, map_location="cpu", weights_only=True)
    cfg = dict(payload["config"])
    cfg["features"] = {**cfg["features"], "type_encoding": "scalar", "relation_scale": 1.0}
    meta = payload["meta"]
    payload["config"] = cfg
    payload["meta"] = {"policy": {"threshold": 0.5, "mode": "plan", "use_action_mask": False, "head": "expert"},
                       "train_info": meta["train_info"], "benchmark": "sequence_prediction", "fold": 0}
    dst.parent.mkdir(parents=True)
    torch.save(payload, dst)


@pytest.mark.slow
def test_sequence_prediction_smoke(tiny_dataset_dir, tmp_path):
    out, results = tmp_path / "sp", tmp_path / "results"
    common = ["--dataset", str(tiny_dataset_dir), "--out", str(out), "--results-dir", str(results), "--folds", "2",
              "--epochs", "1", "--max-assemblies", "0", "--replay", "table", "--threads", "1", "--validity",
              "--validity-epochs", "1", "--validity-min-steps", "20"]
    first = run_script("sequence_prediction", *common, "--only-folds", "1")
    assert "1 of 2 folds not available yet" in first.stdout
    assert (out / "folds" / "fold1.json").exists() and not (out / "folds" / "fold0.json").exists()
    second = run_script("sequence_prediction", *common)  # resumes: fold 1 is reused, fold 0 computed
    assert "fold 1: reusing" in second.stdout and "fold 0: reusing" not in second.stdout
    res, md = _results(results, "sequence_prediction", ["pr_curves.png", "p_at_k.png"])
    assert res["folds_evaluated"] == [0, 1] and [f["fold"] for f in res["per_fold"]] == [0, 1]
    assert "2-fold cross-validation" in md and "evaluated fold(s) 0, 1 of 2" in md
    assert f"{res['num_feasible_used']} feasible assemblies" in md and "5.1 ms" not in md
    assert set(res["planners"]) == SP_PLANNERS and all(f"### {p}" in md or f"**{p}**" in md for p in SP_PLANNERS)
    assert [m["label"] for m in res["models"]] == list(res["planners"])
    assert res["models"][0]["parameters"] == res["per_fold"][0]["parameters"] == 203_309
    for p in res["planners"].values():
        assert p["folds"] == [0, 1] and len(p["seq_auc_macro"]) == 2 and p["by_size"]
    assert {p["id"]: p["head"] for p in res["planners"].values()} == {
        "network": "network", "network_validated": "network", "network_min_validity": "network_min_validity",
        "validity": "validity"}
    assert all(len(c[0]) <= 200 for per in res["curves"].values() for cs in per.values() for c in cs)
    assert all(0.0 <= f["validity_state_error"] <= 1.0 and 0.0 <= f["validity_fact_error"] <= 1.0
               for f in res["per_fold"])
    assert (out / "model.pt").exists()
    assert sorted(p.name for p in (out / "models").iterdir()) == ["fold0.pt", "fold0_validity.pt", "fold1.pt",
                                                                 "fold1_validity.pt"]
    # --models-from evaluates a checkpoint of the code before the refactor: the same network on the same fold
    legacy = tmp_path / "legacy"
    _as_pre_refactor_checkpoint(out / "models" / "fold0.pt", legacy / "models" / "fold0.pt")
    evals = ["--dataset", str(tiny_dataset_dir), "--out", str(tmp_path / "sp_eval"), "--results-dir", str(results),
             "--folds", "2", "--max-folds", "1", "--max-assemblies", "0", "--replay", "table", "--threads", "1",
             "--models-from", str(legacy), "--name", "legacy"]
    run_script("sequence_prediction", *evals)
    again, md2 = _results(results, "sequence_prediction_legacy", ["pr_curves.png"])
    assert again["per_fold"][0]["network_source"].endswith("fold0.pt") and "loaded from" in md2
    net = "relational network, head network"
    for n, d in res["planners"][net]["by_size"].items():  # fold 0 comes first in the per-fold lists
        got = again["planners"][net]["by_size"][n]
        assert [got[k] for k in ("seq_auc", "step_auc", "replay_success")] == [
            d[k][:1] for k in ("seq_auc", "step_auc", "replay_success")]
    # a checkpoint of another split is refused (the test fold would not be held out)
    bad = run_script("sequence_prediction", *evals, "--seed", "1", ok=False)
    assert bad.returncode != 0 and "not trained on fold 0" in bad.stderr
    # other settings do not reuse the stored folds
    third = run_script("sequence_prediction", *common, "--threshold", "0.4", "--report-only")
    assert "2 of 2 folds not available yet" in third.stdout


@pytest.mark.slow
def test_knowledge_transfer_smoke(tiny_dataset_dir, tmp_path):
    out, results = tmp_path / "kt", tmp_path / "results"
    common = ["--dataset", str(tiny_dataset_dir), "--out", str(out), "--results-dir", str(results), "--epochs", "1",
              "--sizes", "3", "4", "5", "--one-to-many-sizes", "4", "--max-test-per-size", "4", "--threads", "1",
              "--validity", "--validity-epochs", "1", "--validity-min-steps", "20"]
    first = run_script("knowledge_transfer", *common, "--only", "baseline,only_4")
    assert "all_but_3: not run in this process" in first.stdout
    assert sorted(p.name for p in (out / "jobs").iterdir()) == ["baseline.json", "only_4.json"]
    second = run_script("knowledge_transfer", *common)
    assert "baseline: reusing" in second.stdout and "only_4: reusing" in second.stdout
    res, md = _results(results, "knowledge_transfer", ["many_to_one.png", "one_to_many.png"])
    jobs = {"baseline", "all_but_3", "all_but_4", "all_but_5", "only_4"}
    assert set(res["jobs"]) == jobs and all(f"`{j}`" in md for j in jobs)
    assert set(res["planners"]) == KT_PLANNERS and all(f"### {p}" in md for p in KT_PLANNERS)
    net = res["planners"]["relational network, head network"]
    assert set(net["many_to_one"]) == {"3", "4", "5"} and set(net["one_to_many"]["4"]) == {"3", "4", "5"}
    for p in res["planners"].values():
        assert set(p["jobs"]) == jobs and set(p["jobs"]["only_4"]) == {"3", "4", "5"}
    assert f"pools A3: {res['pool_sizes']['3']}, A4: {res['pool_sizes']['4']}" in md
    assert f"test sets A3: {res['test_sizes']['3']}" in md and res["test_sizes"]["3"] <= 4


@pytest.mark.slow
def test_ablations_smoke(tiny_dataset_dir, tmp_path):
    results = tmp_path / "results"
    run_script("ablations", "--dataset", str(tiny_dataset_dir), "--out", str(tmp_path / "ab"), "--results-dir",
               str(results), "--name", "smoke", "--epochs", "1", "--pe-size", "3", "--max-test", "4", "--threads", "1")
    res, md = _results(results, "ablations_smoke", ["positional_encoding.png", "thesis_network.png"])
    assert len(res["pe"]["results"]) == 7 and all(f"| {k} |" in md for k in res["pe"]["results"])
    presets = res["variants"]["results"]
    assert list(presets) == PRESET_IDS  # the default is every preset, each built and trained
    for p in presets.values():
        assert p["epochs_run"] == 1 and p["parameters"] > 0 and f"| {p['label']} | {p['parameters']:,} |" in md
    assert presets["thesis"]["parameters"] == 51_701 and presets["relational"]["parameters"] == 203_309
    nets = {pid: p["network"] for pid, p in presets.items()}
    assert (nets["thesis_sb1"]["state_blocks"], nets["thesis_sb3"]["state_blocks"], nets["thesis_ln"]["norm"]) == (
        1, 3, "layer")
    assert nets["thesis_ws"]["features"]["workspace"] and not nets["thesis_ws"]["features"]["contact"]
    assert nets["relational_thesis_inputs"]["relation_layers"] == 3
    assert not nets["relational_thesis_inputs"]["features"]["workspace"]
    assert f"{res['variants']['train']} training / {res['variants']['test']} test assemblies" in md
