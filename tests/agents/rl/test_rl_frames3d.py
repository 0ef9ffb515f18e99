"""The RL baselines on the 3D level (issue 21): ``train_rl`` on a frames3d dataset with defaults, the graph extractor
reading exactly the 3D graph behaviour cloning reads, checkpoints that know their level, and policies acting in
``AssemblySeq3D-v0`` through ``RLPolicy.act``, ``evaluate_rl`` and ``agents.evaluate``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.preprocessing import preprocess_obs

import agents
import asp_gym  # noqa: F401  (registers the envs)
from agents.graph_data import AssemblyTensors, collate
from agents.rl import (
    GraphFeaturesExtractor,
    RLConfig,
    RLPolicy,
    dense_batch_from_obs,
    evaluate_rl,
    rl_network_config,
    train_rl,
)
from agents.rl.inputs3d import GraphInputs3D, graph_inputs_3d
from asp_gym.envs.assembly_seq3d import AssemblySeq3DEnv

TINY = RLConfig(total_timesteps=64, n_envs=2, n_steps=16, batch_size=16, n_epochs=1, buffer_size=200,
                learning_starts=16, train_freq=4, target_update_interval=32, eval_every=32, eval_episodes=None,
                progress=False)


@pytest.fixture(scope="module")
def frames_records(tmp_path_factory):
    """A real frames3d expert dataset: 16 assemblies of 3-5 parts (MuJoCo checks; a few seconds); feasible ones."""
    import experts

    path = tmp_path_factory.mktemp("data") / "frames3d"
    experts.generate_dataset(path, 16, level="frames3d", min_parts=3, max_parts=5, workers=1, progress=False,
                             seed=3, shard_size=16)
    records = [r for r in experts.load_dataset(path) if r.feasible]
    assert len(records) >= 10 and len({r.num_parts for r in records}) >= 2
    return records


def _visited(env, records, rng, steps: int = 4):
    """(obs, info, record, state) of random valid walks through each record's assembly."""
    out = []
    for r in records:
        obs, info = env.reset(options={"assembly": r})
        for _ in range(int(rng.integers(0, steps))):
            valid = np.flatnonzero(info["action_mask"])
            if not len(valid):
                break
            obs, _, term, _, info = env.step(int(rng.choice(valid)))
            if term:
                break
        out.append((obs, info, r, env.unwrapped.state))
    return out


def test_extractor_reads_the_3d_graph_bc_reads(frames_records):
    env = GraphInputs3D(AssemblySeq3DEnv(assemblies=frames_records, max_parts=7))
    walks = _visited(env, frames_records * 2, np.random.default_rng(0))
    stacked = {k: torch.as_tensor(np.stack([w[0][k] for w in walks])) for k in walks[0][0]}
    obs = preprocess_obs(stacked, env.observation_space)  # what SB3 hands the extractor: float32 everywhere
    torch.manual_seed(0)
    fe = GraphFeaturesExtractor(env.observation_space, rl_network_config("compact", "frames3d")).eval()
    single = dense_batch_from_obs(obs, fe.config.features, fe.pe, share_assemblies=False)
    held_seen = False
    with torch.no_grad():
        hp, mask = fe.split(fe(obs))
        logits = fe.network.head(hp).squeeze(-1)
        for k, (_, _, rec, state) in enumerate(walks):
            n = rec.num_parts
            ref = collate([AssemblyTensors.from_assembly(rec.assembly, env.unwrapped.robot)], [0], [state],
                          features=fe.config.features)
            m = ref.x_surface.shape[1]
            # the same inputs, bit for bit: part (flags, pose, on-table, stable / held), surface and edge inputs
            torch.testing.assert_close(single.x_part[k, :n], ref.x_part[0], atol=0.0, rtol=0.0)
            torch.testing.assert_close(single.x_surface[k, :m], ref.x_surface[0], atol=0.0, rtol=0.0)
            torch.testing.assert_close(single.relation[k, :m, :m], ref.relation[0], atol=0.0, rtol=0.0)
            torch.testing.assert_close(logits[k, :n], fe.network.forward_dense(ref)[0], atol=2e-5, rtol=1e-5)
            assert mask[k, :n].all() and not mask[k, n:].any()
            held_seen |= bool(ref.x_part[0, :, -1].any())
    shared = dense_batch_from_obs(obs, fe.config.features, fe.pe)
    assert shared.x_surface.shape[0] == len(frames_records)  # states of one assembly share its graph (status aside)
    assert held_seen  # some walk holds a part, so the status inputs were compared non-trivially


def test_graph_inputs_are_the_bc_tensors(frames_records):
    rec = frames_records[0]
    t = AssemblyTensors.from_assembly(rec.assembly)
    arrays = graph_inputs_3d(rec, None, 7)
    n, m = rec.num_parts, t.num_surfaces
    assert arrays["surface_contact"].shape == (42, 42, 3) and not arrays["surface_contact"][m:].any()
    np.testing.assert_array_equal(arrays["part_on_table"][:n], t.on_table.numpy())
    np.testing.assert_array_equal(arrays["surface_workspace"][:m], t.surface_workspace_m.numpy())
    np.testing.assert_array_equal(arrays["surface_contact"][:m, :m], t.contact_m.numpy())
    with pytest.raises(ValueError, match="more than max_parts=2 slots"):
        graph_inputs_3d(rec, None, 2)


@pytest.mark.parametrize("algo,extractor", [("maskable_ppo", "graph"), ("ppo", "graph"), ("dqn", "graph"),
                                            ("maskable_ppo", "mlp")])
def test_trains_on_a_3d_dataset_reloads_and_acts_in_assemblyseq3d(frames_records, tmp_path, algo, extractor):
    train, test = frames_records[:8], frames_records[8:]
    pol = train_rl(algo, train, eval_assemblies=test, extractor=extractor, config=TINY)
    assert pol.level == pol.train_info["level"] == "frames3d" and pol.env_id == "AssemblySeq3D-v0"
    assert pol.env_options["hold_budget"] == 1 and pol.env_options["max_parts"] == 15  # the 3D env's defaults
    if extractor == "graph":
        assert pol.network.features.level == "frames3d"
    back = RLPolicy.load(pol.save(tmp_path / "rl3d.pt"))
    assert back.level == "frames3d" and back.config == pol.config
    env = gym.make("AssemblySeq3D-v0", max_parts=9)  # other padding than the training envs'; no extra inputs
    walks = _visited(env, test, np.random.default_rng(1))
    acts = [pol.act(o, i) for o, i, _, _ in walks]
    assert acts == [back.act(o, i) for o, i, _, _ in walks]
    if algo == "maskable_ppo":
        assert all(i["action_mask"][a] for (_, i, _, _), a in zip(walks, acts, strict=True) if i["action_mask"].any())
    s1 = evaluate_rl(pol, test, env_kwargs=pol.env_options)
    s2 = agents.evaluate(back, gym.make("AssemblySeq3D-v0"), assemblies=test)
    assert s1.episodes == s2.episodes == len(test)
    assert (s1.success_rate, s1.dead_end_rate, s1.invalid_rate) == (s2.success_rate, s2.dead_end_rate, s2.invalid_rate)


def test_probabilities_of_other_states_use_the_assemblys_stability(frames_records):
    pol = train_rl("maskable_ppo", frames_records[:4], config=RLConfig(**{**TINY.to_dict(), "total_timesteps": 32,
                                                                          "eval_every": 0}))
    env = gym.make("AssemblySeq3D-v0")
    rec = frames_records[0]
    obs, info = env.reset(options={"assembly": rec})
    order = rec.table.first_valid_order()
    states = [sum(1 << a for a in order[:k]) for k in range(len(order))]
    probs = pol.probabilities(obs, states, info=info)
    assert probs.shape == (len(states), 15) and np.allclose(probs.sum(1), 1.0, atol=1e-5)
    for k in range(len(states)):  # each row is the distribution of the env's own observation of that state
        o, i = env.reset(options={"assembly": rec})
        for a in order[:k]:
            o, _, _, _, i = env.step(a)
        np.testing.assert_allclose(probs[k], pol.probabilities(o, info=i)[0], atol=1e-6)
    with pytest.raises(ValueError, match=r"needs info \(with info\['assembly'\]\) to score other states"):
        pol.probabilities(pol.observation(obs, info), states[1:])  # the model's inputs, but no stability facts


def test_a_3d_policy_plans_with_search_in_assemblyseq3d(frames_records):
    """SearchAgent over a 3D RLPolicy: the scorer hands the assembly to probabilities (stable / held flags of the
    states it expands); pruned by the env's table (privileged), every episode of a feasible frame succeeds."""
    pol = train_rl("maskable_ppo", frames_records[:4], config=RLConfig(**{**TINY.to_dict(), "total_timesteps": 32,
                                                                          "eval_every": 0}))
    env = gym.make("AssemblySeq3D-v0")
    agent = agents.SearchAgent(pol, agents.TableMask.from_env(env),
                               search=agents.SearchConfig(time_budget_s=5.0, max_sequences=1))
    feasible = [r for r in frames_records if r.feasible]
    stats = agents.evaluate(agent, env, assemblies=feasible)
    assert stats.episodes == len(feasible) and stats.success_rate == 1.0


def test_levels_never_mix(frames_records, tmp_path):
    from toys import make_record, synthetic_table, toy_assemblies

    flat = [make_record(a, synthetic_table(a, i)) for i, a in enumerate(toy_assemblies())]
    quick = RLConfig(**{**TINY.to_dict(), "total_timesteps": 16, "eval_every": 0})
    flat_pol = train_rl("maskable_ppo", flat, config=quick)
    assert flat_pol.level == "flat" and "level" not in repr(flat_pol)
    pol3d = train_rl("maskable_ppo", frames_records[:4], config=quick)
    obs3d, info3d = gym.make("AssemblySeq3D-v0").reset(options={"assembly": frames_records[0]})
    obs, info = gym.make("AssemblySeq-v0").reset(options={"assembly": flat[0]})
    with pytest.raises(ValueError, match=r"^RLPolicy: this policy was trained on the 'flat' level \(AssemblySeq-v0\), "
                                         r"the observation is of the 'frames3d' level"):
        RLPolicy.load(flat_pol.save(tmp_path / "flat.pt")).act(obs3d, info3d)
    with pytest.raises(ValueError, match="trained on the 'frames3d' level .*observation is of the 'flat' level"):
        pol3d.act(obs, info)
    with pytest.raises(ValueError, match="eval_assemblies of 'flat'; evaluate on assemblies of the training level"):
        train_rl("ppo", frames_records[:4], eval_assemblies=flat, config=quick)
    with pytest.raises(ValueError, match=r"mix the levels \['flat', 'frames3d'\]"):
        train_rl("ppo", frames_records[:2] + flat[:2], config=quick)
    bc = agents.train_bc(flat, network=rl_network_config("compact"), validity=False,
                         train=agents.TrainConfig(epochs=1, progress=False, val_fraction=0.0))
    with pytest.raises(ValueError, match="init_from is a BC policy of the 'flat' level, the training assemblies are "
                                         "'frames3d'"):
        train_rl("maskable_ppo", frames_records[:4], init_from=bc, config=quick)
    with pytest.raises(ValueError, match="network reads 'flat' graphs, the observation is of the 'frames3d' level"):
        GraphFeaturesExtractor(GraphInputs3D(AssemblySeq3DEnv()).observation_space, rl_network_config("compact"))
    with pytest.raises(ValueError, match=r"lacks \['part_on_table', 'surface_contact', 'surface_workspace'\].*"
                                         "GraphInputs3D"):
        GraphFeaturesExtractor(AssemblySeq3DEnv().observation_space, rl_network_config("compact", "frames3d"))


def test_the_buffer_guard_counts_the_3d_graph_inputs(frames_records, monkeypatch):
    """The size guard sees the observations the rollout buffer holds: the 3D graph's inputs included."""
    import agents.rl.train as rl_train

    seen = []
    real = rl_train.check_rl_buffers
    monkeypatch.setattr(rl_train, "check_rl_buffers", lambda algo, cfg, n, space: seen.append(space) or
                        real(algo, cfg, n, space))
    quick = RLConfig(**{**TINY.to_dict(), "total_timesteps": 16, "eval_every": 0})
    train_rl("maskable_ppo", frames_records[:2], config=quick)
    train_rl("maskable_ppo", frames_records[:2], extractor="mlp", config=quick)
    assert "surface_contact" in seen[0].spaces and "surface_contact" not in seen[1].spaces
