"""RLConfig's fields and the RL buffers and checkpoints under the size guard (issue 19, items 2, 6, 10, 11):
wrong values are refused in one line naming the field, before any dataset is loaded or any buffer is
allocated; a loaded policy allocates no rollout of its stored size."""

from __future__ import annotations

import math
import re

import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv

import agents.rl.train
from agents import cli
from agents.checkpoint import CheckpointError
from agents.rl import RLConfig, RLPolicy
from agents.rl.models import build_model, rl_network_config
from agents.size_guard import ModelSizeError, check_rl_buffers
from asp_gym.envs.assembly_seq import AssemblySeqEnv


@pytest.mark.parametrize(("field", "value", "match"), [
    ("total_timesteps", 64.7, r"RLConfig.total_timesteps=64.7: must be an integer >= 1"),
    ("total_timesteps", True, r"RLConfig.total_timesteps=True: must be an integer"),
    ("n_envs", 1.5, r"RLConfig.n_envs=1.5: must be an integer in \[1, 4096\] \(or None\)"),
    ("learning_rate", "x", r"RLConfig.learning_rate='x': must be a finite number > 0"),
    ("learning_rate", math.nan, r"RLConfig.learning_rate=nan: must be a finite number > 0"),
    ("gamma", math.inf, r"RLConfig.gamma=inf: must be a finite number in \[0, 1\]"),
    ("batch_size", 10 ** 9, r"RLConfig.batch_size=1000000000: must be an integer in \[2, 10000000\]"),
    ("n_steps", "64", r"RLConfig.n_steps='64': must be an integer"),
    ("minibatch_episodes", 1, r"RLConfig.minibatch_episodes=1: must be True or False"),
    ("extractor", ["graph"], r"RLConfig.extractor=\['graph'\]: is not one of"),
])
def test_rl_config_refuses_wrong_values_in_one_line(field, value, match):
    with pytest.raises(ValueError, match=match) as info:
        RLConfig(**{field: value})
    assert "\n" not in str(info.value)


def test_train_rl_refuses_a_buffer_that_cannot_fit_before_making_envs(monkeypatch):
    def unreachable(*args, **kwargs):
        raise AssertionError("train_rl made envs before checking the buffer size")

    monkeypatch.setattr(agents.rl.train, "make_vec_env", unreachable)
    with pytest.raises(ModelSizeError, match=r"RLConfig: n_steps=1000000 x n_envs=16 needs a [\d.,]+ GiB"):
        agents.rl.train.train_rl("maskable_ppo", config=RLConfig(n_steps=10 ** 6, n_envs=16, progress=False))
    with pytest.raises(ModelSizeError, match=r"RLConfig: buffer_size=10000000 needs .*lower buffer_size"):
        agents.rl.train.train_rl("dqn", config=RLConfig(buffer_size=10 ** 7, progress=False))


def test_default_buffers_pass_the_guard():
    space = AssemblySeqEnv(workspace_features=True, geometry_features=True, max_parts=24).observation_space
    for algo in ("maskable_ppo", "ppo", "dqn"):
        cfg = RLConfig().resolved(algo)
        check_rl_buffers(algo, cfg, cfg.n_envs, space)


@pytest.mark.parametrize(("flag", "value", "match"), [
    ("--n-steps", "1000000000", r"RLConfig.n_steps=1000000000: must be an integer in \[1, 10000000\]"),
    ("--buffer-size", "10000000000", r"RLConfig.buffer_size=10000000000: must be an integer in"),
    ("--n-steps", "10000000", r"RLConfig: n_steps=10000000 x n_envs=16 needs"),  # the lower bound: 1-part envs
    ("--learning-rate", "nan", r"RLConfig.learning_rate=nan: must be a finite number > 0"),
])
def test_rl_train_refuses_huge_or_nan_flags_before_loading_anything(tmp_path, capsys, flag, value, match):
    missing = tmp_path / "no-dataset"  # never read: the flag is refused first
    argv = ["rl", "train", str(missing), "--out", str(tmp_path / "p.pt"), "--n-envs", "16", flag, value,
            "--algo", "dqn" if flag == "--buffer-size" else "maskable_ppo"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("asp-gym rl: error: "), err
    assert re.search(match, err), err


def test_rl_evaluate_refuses_a_nan_time_budget(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(["rl", "evaluate", str(tmp_path / "p.pt"), "--dataset", str(tmp_path), "--search",
                  "--time-budget-ms", "nan"])
    assert info.value.code == 2
    assert "--time-budget-ms: nan must be a number in [0.001, 3.6e+06]" in capsys.readouterr().err


@pytest.fixture(scope="module")
def rl_file(tmp_path_factory):
    cfg = RLConfig(n_envs=1, progress=False)
    env = AssemblySeqEnv(max_parts=3, min_parts=2, workspace_features=True, geometry_features=True)
    network = rl_network_config("compact")
    model = build_model("maskable_ppo", DummyVecEnv([lambda: env]), cfg, network, for_loading=True)
    pol = RLPolicy(model, "maskable_ppo", cfg, network=network,
                   env_options={"min_parts": 2, "max_parts": 3, "workspace_features": True,
                                "geometry_features": True}, robot=env.robot)
    return pol.save(tmp_path_factory.mktemp("rl") / "p.pt")


def _rewrite(src, dst, edit):
    payload = torch.load(src, weights_only=True)
    edit(payload)
    torch.save(payload, dst)
    return dst


def test_rl_checkpoint_with_a_huge_batch_size_is_refused(rl_file, tmp_path):
    assert RLPolicy.load(rl_file).algo == "maskable_ppo"
    path = _rewrite(rl_file, tmp_path / "b.pt", lambda p: p["config"].update(batch_size=10 ** 9))
    with pytest.raises(CheckpointError, match=r"b.pt: .*RLConfig.batch_size=1000000000: must be an integer in"):
        RLPolicy.load(path)


def test_loaded_policy_allocates_no_rollout_of_its_stored_size(rl_file, tmp_path):
    path = _rewrite(rl_file, tmp_path / "big.pt", lambda p: p["config"].update(batch_size=10 ** 6))
    pol = RLPolicy.load(path)  # before: a 10**6-step rollout buffer (about 2 GB) was allocated to act
    assert pol.model.rollout_buffer.buffer_size == 2 and pol.config.batch_size == 10 ** 6


def test_rl_checkpoint_with_a_huge_network_is_refused(rl_file, tmp_path):
    path = _rewrite(rl_file, tmp_path / "n.pt", lambda p: p["network"].update(hidden_channels=16384,
                                                                              relation_layers=64))
    with pytest.raises(CheckpointError, match=r"n.pt: .*NetworkConfig\(hidden_channels=16384.*above the size guard"):
        RLPolicy.load(path)


def test_unset_batch_and_epochs_follow_the_algorithm_and_extractor():
    from agents.rl.config import (
        BATCH,
        ENVS,
        EPOCHS,
        GRAPH_MASKABLE_PPO_EPOCHS,
        GRAPH_PPO_BATCH,
        GRAPH_PPO_ENVS,
        GRAPH_PPO_EPOCHS,
        GRAPH_PPO_ROLLOUT,
        STEPS,
    )

    cfg = RLConfig()
    assert cfg.batch_size is None and cfg.n_epochs is None and cfg.n_steps is None and cfg.n_envs is None
    for algo in ("maskable_ppo", "ppo"):
        r = cfg.resolved(algo)
        epochs = GRAPH_MASKABLE_PPO_EPOCHS if algo == "maskable_ppo" else GRAPH_PPO_EPOCHS
        assert (r.batch_size, r.n_epochs) == (GRAPH_PPO_BATCH, epochs) == (512, 2 if algo == "maskable_ppo" else 3)
        assert (r.n_envs, r.n_steps) == (GRAPH_PPO_ENVS, GRAPH_PPO_ROLLOUT // GRAPH_PPO_ENVS) == (32, 32)
        assert RLConfig(n_envs=16).resolved(algo).n_steps == 64  # 1,024-step rollouts whatever the envs
        r = RLConfig(extractor="mlp").resolved(algo)
        assert (r.batch_size, r.n_epochs, r.n_envs, r.n_steps) == (BATCH, EPOCHS, ENVS, STEPS) == (128, 10, 16, 64)
    assert cfg.resolved("dqn").batch_size == BATCH and cfg.resolved("dqn").n_envs == ENVS
    assert (RLConfig(vec_env="subproc").resolved("ppo", cpus=2).n_envs, RLConfig(vec_env="subproc").resolved(
        "ppo", cpus=2).n_steps) == (2, STEPS)
    kept = RLConfig(batch_size=64, n_epochs=3, n_steps=8, n_envs=4)
    assert kept.resolved("ppo") == kept  # set: kept
