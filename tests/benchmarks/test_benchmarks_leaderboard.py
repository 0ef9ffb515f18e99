"""benchmarks/leaderboard.py: the whole pipeline on a tiny dataset through its real entry point (every row,
two training seeds, the result file's fields, a resumed report), the expert row's known answer and the RL
checkpoint selection on validation."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[2]
TIMING = ("seconds", "load_average", "plan_ms_median", "plan_ms_p90")


def _run(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONWARNINGS="ignore")
    proc = subprocess.run([sys.executable, "-m", "benchmarks.leaderboard", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return proc


def _without_timing(obj):
    if isinstance(obj, dict):
        return {k: _without_timing(v) for k, v in obj.items() if k not in TIMING}
    if isinstance(obj, list):
        return [_without_timing(v) for v in obj]
    return obj


@pytest.fixture(scope="module")
def tiny_dataset(tiny_dataset_dir):
    import experts

    return experts.load_dataset(tiny_dataset_dir)


@pytest.fixture(scope="module")
def quick_run(tiny_dataset_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("leaderboard")
    _run("--quick", "--dataset", str(tiny_dataset_dir), "--out", str(out / "run"), "--results-dir", str(out))
    return out


def test_every_row_with_intervals_command_and_code_version(quick_run, tiny_dataset_dir):
    import experts
    from benchmarks._leaderboard_agents import AGENTS

    res = json.loads((quick_run / "leaderboard_quick.json").read_text())
    rows = {r["agent"]: r for r in res["rows"]}
    assert list(rows) == ["expert", "masked-random", "masked-random + oracle search (control)",
                          *(a.name for a in AGENTS[2:])]
    assert len(rows) >= 8
    for r in rows.values():
        assert r["command"].startswith(".venv/bin/python -m benchmarks.leaderboard --quick")
        assert set(r["code_version"]) == {"asp_gym", "sources"} and r["code_version"] == res["code_version"]
        for entry in r["results"]["test"].values():
            if entry["skipped"] is None:
                lo, hi = entry["ci95"]
                assert lo <= entry["success"] <= hi and entry["interval"]
    privileged = {name for name, r in rows.items() if r["oracle"]}
    assert privileged == {"expert", "masked-random", "masked-random + oracle search (control)"}
    for name in ("bc-thesis", "bc-relational", "bc-relational-validity", "maskable-ppo-graph", "ppo-graph",
                 "dqn-graph"):
        r = rows[name]
        modes = r["results"]["test"]
        assert r["seeds"] == [0, 1] and modes["greedy"]["interval"] == "t over 2 training seeds"
        assert [p["seed"] for p in modes["greedy"]["per_seed"]] == [0, 1]
        assert all(p["interval"].startswith("wilson over") and len(p["success_ci95"]) == 2
                   for p in modes["greedy"]["per_seed"])
        assert modes["oracle search"]["oracle"] and not modes["model-only search"]["privileged"]
        assert modes["greedy"]["privileged"] == (name == "maskable-ppo-graph")  # acts among the env's mask
        assert r["given"]["selection"] and r["given"]["inputs"]
    # known answers: the expert and the control solve exactly the feasible test assemblies
    test = experts.load_dataset(tiny_dataset_dir).split((0.6, 0.2, 0.2), seed=0)[2][:6]
    feasible = sum(r.feasible for r in test) / len(test)
    assert rows["expert"]["results"]["test"]["greedy"]["success"] == pytest.approx(feasible)
    control = rows["masked-random + oracle search (control)"]["results"]["test"]["oracle search"]
    assert control["success"] == pytest.approx(feasible) and control["oracle"]
    md = (quick_run / "leaderboard_quick.md").read_text()
    assert "oracle search (privileged)" in md and "What each row is given" in md


def test_a_second_run_reuses_every_job_and_reports_the_same(quick_run, tiny_dataset_dir):
    first = json.loads((quick_run / "leaderboard_quick.json").read_text())
    proc = _run("--quick", "--dataset", str(tiny_dataset_dir), "--out", str(quick_run / "run"), "--report-only",
                "--results-dir", str(quick_run / "again"))
    assert proc.stdout.count("reusing") == 2 + 6 * 2  # expert, masked-random, 6 trained rows x 2 seeds
    again = json.loads((quick_run / "again" / "leaderboard_quick.json").read_text())
    strip = [{k: v for k, v in r.items() if k != "command"} for r in _without_timing(first["rows"])]
    assert strip == [{k: v for k, v in r.items() if k != "command"} for r in _without_timing(again["rows"])]


def test_the_expert_row_follows_the_records_solutions(tiny_dataset):
    import agents
    from benchmarks._leaderboard_agents import ExpertPlan

    recs = tiny_dataset[:12]
    (row,) = agents.benchmark(ExpertPlan(recs), records=recs, modes=("greedy",), control=False).rows
    assert row.success_rate == sum(r.feasible for r in recs) / len(recs) and row.invalid_rate == 0.0


def test_rl_selection_restores_the_best_validation_checkpoint(tiny_dataset):
    import agents
    from benchmarks._leaderboard_agents import ValSnapshots

    snaps = ValSnapshots(32)
    pol = agents.train_rl("maskable_ppo", tiny_dataset.feasible_only()[:8], eval_assemblies=tiny_dataset[8:12],
                          total_timesteps=64, n_envs=2, n_steps=16, batch_size=16, eval_every=32,
                          eval_episodes=None, extractor="mlp", progress=False, callback=snaps)
    curve = pol.train_info["curve"]
    assert [p["timesteps"] for p in curve] == sorted(snaps.states) == [0, 32, 64]
    final = {k: v.clone() for k, v in pol.model.policy.state_dict().items()}
    fake = [dict(p, success_rate=s) for p, s in zip(curve, (0.5, 0.75, 0.75), strict=True)]
    assert snaps.restore(pol, fake) == {"selected_timesteps": 64, "restored": False, "val_success": 0.75}
    assert all(torch.equal(v, final[k]) for k, v in pol.model.policy.state_dict().items())  # the later tie
    fake = [dict(p, success_rate=s) for p, s in zip(curve, (1.0, 0.5, 0.25), strict=True)]
    assert snaps.restore(pol, fake) == {"selected_timesteps": 0, "restored": True, "val_success": 1.0}
    now = pol.model.policy.state_dict()
    assert all(torch.equal(now[k], v) for k, v in snaps.states[0].items())
    assert any(not torch.equal(now[k], final[k]) for k in final)  # 64 steps of training changed the weights
