"""The graph features extractor: the BC network's trunk on padded observations, as SB3 feeds them."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from stable_baselines3.common.preprocessing import preprocess_obs
from toys import toy_assemblies

from agents import network_config
from agents.graph_data import AssemblyTensors, collate
from agents.rl import GraphFeaturesExtractor, dense_batch_from_obs, rl_network_config
from agents.rl.extractor import PADDING_LOGIT, PartActorCritic
from asp_gym.envs.assembly_seq import AssemblySeqEnv

NETWORKS = {"compact": rl_network_config("compact"), "small": rl_network_config("small"), "thesis": network_config("thesis", hidden_channels=16),
            "relational": network_config("relational", hidden_channels=16, relation_heads=2)}


def _observations(env, toys, rng):
    """Observations of assemblies of 3 and 4 parts in random reachable states (padded to max_parts=7)."""
    obs, states = [], []
    for k in range(12):
        a = toys[k % len(toys)]
        o, info = env.reset(options={"assembly": a})
        for _ in range(int(rng.integers(0, a.num_parts))):
            valid = np.flatnonzero(info["action_mask"])
            if not len(valid):
                break
            o, _, term, _, info = env.step(int(rng.choice(valid)))
            if term:
                break
        obs.append(o)
        states.append((a, env.state))
    return obs, states


@pytest.fixture(scope="module")
def batch():
    from toys import synthetic_table

    from asp_gym.episodes import PooledAssembly

    toys = toy_assemblies()
    env = AssemblySeqEnv(assemblies=[PooledAssembly(a, synthetic_table(a, 0)) for a in toys],
                         workspace_features=True, geometry_features=True)
    obs, states = _observations(env, [PooledAssembly(a, synthetic_table(a, 0)) for a in toys],
                                np.random.default_rng(0))
    stacked = {k: torch.as_tensor(np.stack([o[k] for o in obs])) for k in obs[0]}
    # exactly what SB3 hands the extractor: every array cast to float32 (surface_part included)
    return env, preprocess_obs(stacked, env.observation_space), [(s[0].assembly, s[1]) for s in states]


@pytest.mark.parametrize("name", sorted(NETWORKS))
def test_extractor_matches_the_bc_network_on_mixed_padded_batches(batch, name):
    env, obs, states = batch
    assert obs["surface_part"].dtype == torch.float32 and obs["part_mask"].dtype == torch.float32
    torch.manual_seed(0)
    fe = GraphFeaturesExtractor(env.observation_space, NETWORKS[name]).eval()
    with torch.no_grad():
        feats = fe(obs)
        assert feats.shape == (len(states), 7 * (fe.channels + 1))
        hp, mask = fe.split(feats)
        logits = fe.network.head(hp).squeeze(-1)
        for k, (a, s) in enumerate(states):
            n = a.num_parts
            ref = fe.network.forward_dense(collate([AssemblyTensors.from_assembly(a, env.robot)], [0], [s],
                                                   features=fe.config.features))[0]
            torch.testing.assert_close(logits[k, :n], ref, atol=2e-5, rtol=1e-5)
            assert mask[k, :n].all() and not mask[k, n:].any()
            assert not hp[k, n:].any()  # padding parts embed to zeros


def test_grouping_states_of_one_assembly_changes_nothing(batch):
    env, obs, _ = batch
    fe = GraphFeaturesExtractor(env.observation_space, NETWORKS["relational"]).eval()
    shared = dense_batch_from_obs(obs, fe.config.features, fe.pe)
    single = dense_batch_from_obs(obs, fe.config.features, fe.pe, share_assemblies=False)
    assert shared.x_surface.shape[0] == len(toy_assemblies()) < single.x_surface.shape[0] == 12
    with torch.no_grad():
        torch.testing.assert_close(fe.network.embed_dense(shared), fe.network.embed_dense(single), atol=2e-5, rtol=1e-5)


def test_per_part_logits_mask_padding(batch):
    env, obs, states = batch
    fe = GraphFeaturesExtractor(env.observation_space, NETWORKS["compact"])
    head = PartActorCritic(fe.num_parts, fe.channels)
    with torch.no_grad():
        f = fe(obs)
        logits, value = head(f)
    for k, (a, _) in enumerate(states):
        assert (logits[k, a.num_parts:] == PADDING_LOGIT).all() and (logits[k, : a.num_parts] > -1e3).all()
    assert value.shape == (len(states), head.latent_dim_vf)


def test_missing_inputs_are_named():
    env = AssemblySeqEnv()  # no workspace or geometry features
    with pytest.raises(ValueError, match=r"lacks \['part_workspace', 'surface_contact', 'surface_workspace'\]"):
        GraphFeaturesExtractor(env.observation_space, "relational")
    GraphFeaturesExtractor(env.observation_space, "thesis")  # the thesis inputs are in the default observation
    with pytest.raises(ValueError, match="random encodings"):
        from agents.features import FeatureConfig

        GraphFeaturesExtractor(env.observation_space, network_config("thesis", features=FeatureConfig(pe_mode="random")))


def test_observations_in_metres_give_the_old_outputs(batch):
    """The observation was in cm (relation distances, part_workspace, contact lengths) before the SI change;
    a policy whose network config predates the unit fields gives the same outputs on the metres."""
    import dataclasses

    env, obs, _ = batch
    torch.manual_seed(0)
    fe = GraphFeaturesExtractor(env.observation_space, NETWORKS["relational"]).eval()
    old = dict(obs)
    sp = torch.round(obs["surface_part"])
    same = sp.unsqueeze(-1) == sp.unsqueeze(-2)
    rel = obs["surface_relation"]
    old["surface_relation"] = torch.where(same | (rel < 0), rel, rel * 100.0)  # the old observation [cm]
    old["surface_contact"] = torch.cat([obs["surface_contact"][..., :1], obs["surface_contact"][..., 1:] * 100.0], -1)
    old["part_workspace"] = (obs["part_workspace"] * 100.0) / 100.0  # old obs [cm], then the old extractor's / 100
    raw = dataclasses.replace(fe.config.features, relation_unit_m=1.0, workspace_unit_m=1.0, contact_unit_m=1.0)
    assert float(old["surface_relation"].max()) > 10.0
    new_b = dense_batch_from_obs(obs, fe.config.features, fe.pe)
    old_b = dense_batch_from_obs(old, raw, fe.pe)  # units 1: the arrays as the old extractor fed them
    with torch.no_grad():
        diff = (fe.network.embed_dense(new_b) - fe.network.embed_dense(old_b)).abs().max()
    assert float(diff) < 1e-5


def test_one_pass_per_assembly_size_gives_the_one_batch_embeddings(batch):
    from agents.rl.extractor import embed_by_size

    env, obs, states = batch
    fe = GraphFeaturesExtractor(env.observation_space, NETWORKS["compact"]).eval()
    b = dense_batch_from_obs(obs, fe.config.features, fe.pe)
    assert len({a.num_parts for a, _ in states}) == 2  # the toy batch mixes 3- and 4-part assemblies
    with torch.no_grad():
        torch.testing.assert_close(embed_by_size(fe.network, b), fe.network.embed_dense(b), atol=2e-5, rtol=1e-5)
    grads = []
    for embed in (embed_by_size, type(fe.network).embed_dense):  # the same gradients, too
        fe.network.zero_grad()
        embed(fe.network, b).square().sum().backward()
        grads.append([p.grad.clone() for p in fe.network.parameters() if p.grad is not None])
    assert len(grads[0]) == len(grads[1]) > 10
    for g_sizes, g_one in zip(*grads, strict=True):
        torch.testing.assert_close(g_sizes, g_one, atol=1e-3, rtol=1e-3)


@pytest.mark.parametrize("name", ["compact", "small", "thesis", "state_aware"])
def test_inference_cache_reuses_assemblies_and_forgets_changed_weights(batch, name):
    """The cached inference path (surface inputs converted only for the assemblies the cache misses; the full
    batch for networks whose surface blocks read the state) gives the embeddings of one uncached pass."""
    env, obs, _ = batch
    nets = dict(NETWORKS, state_aware=network_config("relational", hidden_channels=16, relation_heads=2, state_blocks=1))
    torch.manual_seed(0)
    fe = GraphFeaturesExtractor(env.observation_space, nets[name]).eval()
    tol = {"atol": 1e-4, "rtol": 1e-4}  # float rounding: misses of a few assemblies run padded in one pass
    with torch.no_grad():
        ref = fe.network.embed_dense(dense_batch_from_obs(obs, fe.config.features, fe.pe))
        first = fe(obs)
        assert fe.cache.misses == len(toy_assemblies()) and fe.cache.hits == 0
        again = fe(obs)
        assert fe.cache.hits == len(toy_assemblies())  # no surface block ran the second time
        torch.testing.assert_close(again, first, atol=0.0, rtol=0.0)
        hp, _ = fe.split(first)
        torch.testing.assert_close(hp[:, : ref.shape[1]], ref, **tol)
        fe.network.surface_convs[0].lin_l.weight.mul_(0.5)  # a weight changes in place (an optimizer step)
        changed = fe(obs)
        assert fe.cache.misses == 2 * len(toy_assemblies())
        new_ref = fe.network.embed_dense(dense_batch_from_obs(obs, fe.config.features, fe.pe))
        torch.testing.assert_close(fe.split(changed)[0][:, : new_ref.shape[1]], new_ref, **tol)
    fe.train()
    with torch.no_grad():
        fe(obs)  # training mode (dropout): the cache is not used
    assert fe.cache.misses == 2 * len(toy_assemblies())


def test_cached_rollout_inference_gives_the_actions_and_values_of_the_uncached_pass(batch):
    """What a rollout computes (no autograd: the cache, the lean surface inputs) against the training path."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.rl import RLConfig
    from agents.rl.models import build_model

    env, obs, _ = batch
    model = build_model("maskable_ppo", DummyVecEnv([lambda: env]), RLConfig(progress=False), rl_network_config(),
                        for_loading=True)
    policy = model.policy
    policy.set_training_mode(False)
    with torch.no_grad():  # a rollout step: the cached path
        dist = policy.get_distribution(obs)
        values = policy.predict_values(obs)
    assert policy.features_extractor.cache.misses == len(toy_assemblies())
    with torch.enable_grad():  # the path the update takes, without dropout (eval mode)
        ref_dist = policy.get_distribution(obs)
        ref_values = policy.predict_values(obs)
    torch.testing.assert_close(dist.distribution.logits, ref_dist.distribution.logits.detach(), atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(values, ref_values.detach(), atol=1e-5, rtol=1e-4)
    assert torch.equal(dist.distribution.probs.argmax(1), ref_dist.distribution.probs.argmax(1))
