"""Behaviour cloning on the 3D level (issue 21's public API): ``agents.train_bc(dataset)`` with defaults on a
frames3d dataset, ``policy.plan(a)`` on an Assembly3D (no simulator), checkpoints, and ``agents.evaluate`` in
``AssemblySeq3D-v0``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from test_agents_bc_policy import forbid_simulation

import agents
import asp_gym  # noqa: F401  (registers the envs)
from agents.bc_policy import BCPolicy
from agents.model import network_config
from agents.samples import build_samples
from agents.train import dataset_level


@pytest.fixture(scope="module")
def frames_records(tmp_path_factory):
    """A real frames3d expert dataset: 16 assemblies of 3-4 parts (MuJoCo checks; a few seconds)."""
    import experts

    path = tmp_path_factory.mktemp("data") / "frames3d"
    experts.generate_dataset(path, 16, level="frames3d", min_parts=3, max_parts=4, workers=1, progress=False,
                             seed=2, shard_size=16)
    data = experts.load_dataset(path)
    assert data.level == "frames3d"
    return data


@pytest.fixture(scope="module")
def frames_policy(frames_records):
    """The network alone (its own head): the plans below test the network's 3D graph path."""
    return agents.train_bc(frames_records, epochs=2, validity=False, progress=False)


def test_samples_carry_the_3d_graph(frames_records):
    s = build_samples(frames_records)
    feasible = [r for r in frames_records if r.feasible]
    assert s.num_assemblies == len(feasible) >= 10 and dataset_level(s) == dataset_level(frames_records) == "frames3d"
    for t, rec in zip(s.assemblies, feasible, strict=True):
        assert t.level == "frames3d" and t.num_surfaces == 6 * rec.num_parts
        assert t.stability == rec.table.stability  # the geometry gives the table's stability facts
    b = next(s.batches(64, features=network_config("relational", features={"level": "frames3d"}).features))
    held = b.x_part[..., -1]
    assert bool(((held == 1) <= (b.flags == 1)).all())  # only placed parts are held


def test_train_bc_on_frames3d_and_its_default_validity_model(frames_policy, frames_records):
    pol = frames_policy
    assert pol.validity is None and pol.head == "network" and pol.threshold == 0.5
    assert pol.config.variant == "relational" and pol.config.features.level == "frames3d"
    assert pol.train_info["variant"] == "relational" and len(pol.train_info["history"]) == 2
    from agents.train import _validity_config  # the default: the level's validity model with the given rule
    assert _validity_config(None, "frames3d") == agents.ValidityModel3DConfig()
    assert agents.ValidityModel3DConfig().set_terms == "rule"
    with pytest.raises(ValueError, match="is for another level"):  # the flat validity model's config
        agents.train_bc(frames_records, validity=agents.ValidityModelConfig(), epochs=1, progress=False)
    with pytest.raises(ValueError, match="reads 'flat' graphs, the dataset is 'frames3d'"):
        agents.train_bc(frames_records, network=network_config("thesis"), epochs=1, progress=False)


def test_plans_of_a_3d_assembly_replay_and_survive_a_checkpoint(frames_policy, frames_records, tmp_path,
                                                                monkeypatch):
    rec = next(r for r in frames_records if r.feasible and r.num_parts == 4)
    path = tmp_path / "bc3d.pt"
    frames_policy.save(path)
    loaded = BCPolicy.load(path)
    assert loaded.config == frames_policy.config and loaded.head == "network"
    env = gym.make("AssemblySeq3D-v0", assemblies=[rec])
    attempted = forbid_simulation(monkeypatch)
    plans = frames_policy.plan(rec.assembly, threshold=0.0, max_sequences=3)
    again = loaded.plan(rec.assembly, threshold=0.0, max_sequences=3)
    assert attempted == []
    assert len(plans) >= 1 and all(sorted(p.sequence) == list(range(rec.num_parts)) for p in plans)
    assert [p.sequence for p in again] == [p.sequence for p in plans]
    np.testing.assert_allclose([p.score for p in again], [p.score for p in plans])
    monkeypatch.undo()
    top = plans[0].sequence
    obs, info = env.reset(options={"assembly": rec.assembly})
    for a in top:
        obs, _, terminated, _, info = env.step(a)
        if terminated:
            break
    assert info["is_success"] == rec.table.is_valid_sequence(top)  # the env and the record's table agree


def test_evaluate_runs_on_assembly_seq3d(frames_policy, frames_records):
    recs = [r for r in frames_records if r.feasible]
    env = gym.make("AssemblySeq3D-v0", assemblies=recs)
    res = agents.evaluate(frames_policy, env, episodes=4, seed=0)
    assert res.episodes == 4
    assert res.success_rate + res.dead_end_rate + res.invalid_rate == pytest.approx(1.0)
    greedy = agents.evaluate(BCPolicy(frames_policy.model, mode="greedy"), env, episodes=4, seed=0)
    assert greedy.episodes == 4 and greedy.mean_steps >= 1


def test_cli_train_takes_the_level_from_the_dataset(frames_records, tmp_path, capsys):
    from agents import cli

    ckpt = tmp_path / "m3d.pt"
    assert cli.main(["train", str(frames_records.path), "--out", str(ckpt), "--epochs", "1", "--no-progress",
                     "--validity-min-steps", "20", "--validity-hidden", "16"]) == 0
    assert "fitted the validity model" in capsys.readouterr().out  # the 3D model, by default
    pol = agents.BCPolicy.load(ckpt)
    assert pol.config.features.level == "frames3d" and pol.validity is not None and pol.head == "validity"
    assert pol.validity.config.hidden == 16 and pol.validity.config.set_terms == "rule"
    assert cli.main(["train", str(frames_records.path), "--out", str(ckpt), "--epochs", "1", "--no-progress",
                     "--no-validity"]) == 0
    assert agents.BCPolicy.load(ckpt).validity is None
