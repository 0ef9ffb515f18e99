"""Each RL baseline trains for a tiny budget on toy assemblies, is saved, reloads and acts identically."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from toys import make_record, synthetic_table, toy_assemblies

import agents
from agents.rl import RLConfig, RLPolicy, evaluate_rl, rl_network_config, train_rl
from asp_gym.envs.assembly_seq import AssemblySeqEnv

TINY = RLConfig(total_timesteps=64, n_envs=2, n_steps=16, batch_size=16, n_epochs=1, buffer_size=200,
                learning_starts=16, train_freq=4, target_update_interval=32, eval_every=32, eval_episodes=None,
                progress=False)


@pytest.fixture(scope="module")
def records():
    """Every toy assembly with several synthetic tables: the first half trains, the second evaluates."""
    return [make_record(a, synthetic_table(a, 10 * i + k)) for k in range(4) for i, a in enumerate(toy_assemblies())]


def _obs_and_infos(policy: RLPolicy, recs, steps: int = 3):
    env = AssemblySeqEnv(**policy.env_options, robot=policy.robot)
    out = []
    rng = np.random.default_rng(1)
    for r in recs:
        obs, info = env.reset(options={"assembly": r})
        for _ in range(steps):
            out.append((obs, info))
            valid = np.flatnonzero(info["action_mask"])
            if not len(valid):
                break
            obs, _, term, _, info = env.step(int(rng.choice(valid)))
            if term:
                break
    return out


@pytest.mark.parametrize("algo,extractor", [("maskable_ppo", "graph"), ("ppo", "graph"), ("dqn", "graph"),
                                            ("maskable_ppo", "mlp"), ("ppo", "mlp"), ("dqn", "mlp")])
def test_trains_saves_reloads_and_acts_identically(records, tmp_path, algo, extractor):
    train, test = records[:8], records[8:]
    pol = train_rl(algo, train, eval_assemblies=test, extractor=extractor, config=TINY)
    info = pol.train_info
    assert info["timesteps"] >= TINY.total_timesteps and [c["timesteps"] for c in info["curve"]][0] == 0
    assert info["final_eval"]["episodes"] == len(test)
    path = pol.save(tmp_path / "model.pt")
    back = RLPolicy.load(path)
    assert back.algo == algo and back.config == pol.config and back.robot == pol.robot
    pairs = _obs_and_infos(pol, test)
    a1 = [pol.act(o, i) for o, i in pairs]
    a2 = [back.act(o, i) for o, i in pairs]
    assert a1 == a2
    np.testing.assert_allclose(pol.probabilities(*pairs[0][:1]), back.probabilities(*pairs[0][:1]), atol=1e-6)
    s1, s2 = evaluate_rl(pol, test, env_kwargs=pol.env_options), evaluate_rl(back, test, env_kwargs=back.env_options)
    assert (s1.success_rate, s1.dead_end_rate, s1.invalid_rate) == (s2.success_rate, s2.dead_end_rate, s2.invalid_rate)
    # the batched evaluation gives the episodes agents.evaluate gives
    env = AssemblySeqEnv(**pol.env_options)
    s3 = agents.evaluate(pol, env, assemblies=test)
    assert (s3.success_rate, s3.dead_end_rate, s3.invalid_rate) == (s1.success_rate, s1.dead_end_rate, s1.invalid_rate)
    if algo == "maskable_ppo":
        assert s1.invalid_rate == 0.0


def test_maskable_predict_is_given_the_masks(records):
    """An untrained MaskablePPO's greedy action: with the mask it is valid; the same model's predict without
    masks (which sb3-contrib allows and silently ignores) picks an invalid part in some of these states."""
    pol = train_rl("maskable_ppo", records[:4], extractor="graph",
                   config=TINY.__class__(**{**TINY.to_dict(), "total_timesteps": 32, "eval_every": 0}))
    unmasked_invalid = 0
    for obs, info in _obs_and_infos(pol, records, steps=4):
        a = pol.act(obs, info)
        assert info["action_mask"][a] == 1
        raw, _ = pol.model.predict(obs, deterministic=True)
        unmasked_invalid += int(info["action_mask"][int(raw)] == 0)
    assert unmasked_invalid > 0
    with pytest.raises(ValueError, match="needs info\\['action_mask'\\]"):
        pol.act(obs, {})


def test_the_training_envs_draw_from_one_shared_pool(records):
    """Every env of the vector env draws from (and caches in) one EpisodePool, so an assembly's observation
    arrays are built once, not once per env."""
    from stable_baselines3.common.callbacks import BaseCallback

    seen = []

    class Pools(BaseCallback):
        def _on_step(self) -> bool:
            seen.append([e.unwrapped.episode_pool for e in self.training_env.envs])
            return False  # one step is enough

    train_rl("maskable_ppo", records[:4], extractor="graph", callback=Pools(),
             config=TINY.__class__(**{**TINY.to_dict(), "total_timesteps": 32, "eval_every": 0, "n_envs": 3}))
    pools = seen[0]
    assert len(pools) == 3 and pools[0] is not None and all(p is pools[0] for p in pools)
    assert len(pools[0]) == 4


def test_init_from_bc_copies_the_network(records):
    bc = agents.train_bc(records[:8], network=rl_network_config("compact"), validity=False,
                         train=agents.TrainConfig(epochs=1, progress=False, val_fraction=0.0))
    pol = train_rl("maskable_ppo", records[:8], init_from=bc,
                   config=TINY.__class__(**{**TINY.to_dict(), "total_timesteps": 16, "n_epochs": 1, "eval_every": 0,
                                            "learning_rate": 1e-12}))
    fe = pol.model.policy.features_extractor
    for k, v in bc.model.state_dict().items():
        torch.testing.assert_close(fe.network.state_dict()[k], v, atol=1e-6, rtol=0)
    # the greedy RL action is the BC network's most probable valid part
    for obs, info in _obs_and_infos(pol, records[8:], steps=2):
        p = bc.probabilities(info["assembly"], [int(sum(int(f) << i for i, f in enumerate(obs["part_features"][:, 0])))],
                             head="network")[0]
        mask = info["action_mask"][: len(p)].astype(bool)
        assert pol.act(obs, info) == int(np.flatnonzero(mask)[np.argmax(p[mask])])
    with pytest.raises(ValueError, match="init_from needs extractor='graph'"):
        train_rl("ppo", records[:4], init_from=bc, extractor="mlp", config=TINY)


def test_argument_errors(records, tmp_path):
    with pytest.raises(ValueError, match="algo='a2c' is not one of"):
        train_rl("a2c", records)
    with pytest.raises(ValueError, match="total_timesteps=0"):
        RLConfig(total_timesteps=0)
    with pytest.raises(ValueError, match=r"^train_rl: unknown option 'n_env' \(did you mean 'n_envs'\?\)"):
        train_rl("ppo", records, config=TINY, n_env=2)  # refused before any env is made
    with pytest.raises(ValueError, match="total_timesteps=0"):
        train_rl("ppo", records, config=TINY, total_timesteps=0)  # a change is checked like the config
    with pytest.raises(ValueError, match="give the training assemblies once"):
        train_rl("ppo", records, env_kwargs={"assemblies": records}, config=TINY)
    with pytest.raises(FileNotFoundError, match="no such RL policy file"):
        RLPolicy.load(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match=r"not a readable asp_gym.rl RL policy: not a torch.save file"):
        RLPolicy.load(tmp_path / "junk.pt")
    with pytest.raises(ValueError, match="is a directory, not an RL policy file"):
        RLPolicy.load(tmp_path)
    torch.save({"format": "asp_gym.bc", "version": 1}, tmp_path / "bc.pt")
    with pytest.raises(ValueError, match="load it with agents.BCPolicy.load"):
        RLPolicy.load(tmp_path / "bc.pt")
    quick = TINY.__class__(**{**TINY.to_dict(), "total_timesteps": 16, "eval_every": 0})
    pol = train_rl("ppo", records[:4], extractor="mlp", config=quick)
    with pytest.raises(ValueError, match="is a directory"):
        pol.save(tmp_path)
    with pytest.raises(ValueError, match="is a directory"):  # checked before training
        train_rl("ppo", records[:4], extractor="mlp", config=quick.__class__(**{**quick.to_dict(),
                                                                              "total_timesteps": 10**9}), out=tmp_path)


def test_tensorboard_logs_and_progress_bar(records, tmp_path, capsys):
    cfg = TINY.__class__(**{**TINY.to_dict(), "total_timesteps": 32, "tensorboard_log": str(tmp_path / "tb"),
                            "progress": True})
    pol = train_rl("maskable_ppo", records[:8], eval_assemblies=records[8:], extractor="mlp", config=cfg)
    events = list((tmp_path / "tb").rglob("events.out.tfevents.*"))
    assert events and events[0].parent.name.startswith("maskable_ppo_mlp")
    assert "train_rl maskable_ppo" in capsys.readouterr().err  # the tqdm bar
    assert pol.train_info["curve"][-1]["timesteps"] == pol.train_info["timesteps"]


def test_learning_leaves_no_sb3_log_folder(records, tmp_path, monkeypatch):
    """SB3's default logger makes an empty ``<tmp>/SB3-<date>`` folder at every ``learn``; train_rl's writes nowhere
    unless a TensorBoard directory is asked for (the same run with SB3's own logger leaves one folder)."""
    import tempfile

    from stable_baselines3.common.utils import configure_logger

    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where SB3 puts its folders
    quick = TINY.__class__(**{**TINY.to_dict(), "total_timesteps": 16, "eval_every": 0})
    for algo in ("maskable_ppo", "dqn"):
        train_rl(algo, records[:4], extractor="mlp", config=quick)
    assert list(tmp_path.glob("SB3-*")) == []
    configure_logger(verbose=0)  # what SB3's learn does without a custom logger
    assert len(list(tmp_path.glob("SB3-*"))) == 1
