"""Smoke run of benchmarks/profile_rl.py on a tiny dataset: the breakdown adds up and names the graph parts."""

from __future__ import annotations

import json

from benchmarks import profile_rl


def test_profile_rl_quick(tiny_dataset_dir, tmp_path):
    res = profile_rl.main(["--quick", "--dataset", str(tiny_dataset_dir), "--results-dir", str(tmp_path)])
    assert set(res["arms"]) == {"maskable_ppo_graph", "dqn_graph"}
    ppo = res["arms"]["maskable_ppo_graph"]
    assert ppo["timesteps"] >= 256 and ppo["steps_per_s"] > 0 and ppo["steps_per_cpu_s"] > 0
    parts = ppo["seconds"]
    for key in ("rollout: env step", "rollout: graph network", "rollout: obs to dense batch",
                "rollout: surface cache (lookups, misses computed)", "update: graph network",
                "update: optimizer step", "update: loss, backward, SB3"):
        assert parts[key] > 0, key
    assert abs(sum(parts.values()) - ppo["learn_seconds"]) < 1e-6  # exclusive parts: nothing counted twice
    assert min(parts.values()) > -1e-3
    assert ppo["calls"]["update: optimizer step"] == ppo["n_epochs"] * (ppo["n_envs"] * ppo["n_steps"] // ppo["batch_size"])
    stored = json.loads((tmp_path / "profile_rl_quick.json").read_text())
    assert stored["arms"]["dqn_graph"]["algo"] == "dqn"
    md = (tmp_path / "profile_rl_quick.md").read_text()
    assert "do not edit by hand" in md and "## maskable_ppo_graph" in md and "update: graph network" in md
