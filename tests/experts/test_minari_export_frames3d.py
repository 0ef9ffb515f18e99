"""A frames3d expert dataset exported as a Minari dataset: the 3D env's spec (with the hold budget) recorded, and
every episode replayed to success through the recovered env, step by step equal to what was stored."""

from __future__ import annotations

import minari
import numpy as np
import pytest

from experts import GenerationConfig, episode_assembly, export_minari, generate_dataset, load_dataset


@pytest.fixture
def minari_root(tmp_path, monkeypatch):
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


@pytest.mark.parametrize("budget", [0, 1])
def test_frames3d_round_trip(tmp_path, minari_root, budget):
    cfg = GenerationConfig(level="frames3d", hold_budget=budget, infeasible_fraction=0.0, min_parts=3,
                           max_parts=4, seed=1, shard_size=3, workers=1)
    generate_dataset(tmp_path / "ds", 3, cfg, progress=False)
    records = list(load_dataset(tmp_path / "ds"))
    export_minari(tmp_path / "ds", "asp_gym/frames-v0", sequences_per_assembly=2, seed=0, progress=False)
    ds = minari.load_dataset("asp_gym/frames-v0")
    assert ds.env_spec.id == "AssemblySeq3D-v0" and ds.env_spec.kwargs["hold_budget"] == budget
    assert ds.total_episodes == 2 * len(records)
    env = ds.recover_environment()
    assert env.unwrapped.hold_budget == budget
    for ep in ds.iterate_episodes():
        assembly = episode_assembly(ds, ep.id)
        assert assembly == records[ep.id // 2].assembly and assembly.level == "frames3d"
        obs, info = env.reset(options={"assembly": assembly})
        for key, value in obs.items():
            np.testing.assert_array_equal(ep.observations[key][0], value)
        for t, action in enumerate(ep.actions):
            assert info["action_mask"][action] == 1
            obs, reward, terminated, truncated, info = env.step(int(action))
            for key, value in obs.items():
                np.testing.assert_array_equal(ep.observations[key][t + 1], value)
            assert (reward, terminated) == (ep.rewards[t], ep.terminations[t])
        assert info["is_success"]
