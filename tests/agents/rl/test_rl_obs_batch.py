"""The observation -> dense batch conversion of the graph extractor (agents/rl/obs_batch.py) against the code it
replaced (tests/_support/rl_obs_reference.py): the same batch, bit for bit, graphs in the same order."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from rl_obs_reference import reference_dense_batch
from stable_baselines3.common.preprocessing import preprocess_obs
from toys import synthetic_table, toy_assemblies

from agents.features import sinusoidal_encoding
from agents.rl import rl_network_config
from agents.rl.obs_batch import assembly_groups, dense_batch_and_keys
from asp_gym.envs.assembly_seq import AssemblySeqEnv
from asp_gym.episodes import PooledAssembly

FIELDS = ("x_surface", "relation", "surface_mask", "surface_part", "graph_index", "x_part", "part_mask")


@pytest.fixture(scope="module")
def env():
    items = [PooledAssembly(a, synthetic_table(a, 0)) for a in toy_assemblies()]
    return AssemblySeqEnv(assemblies=items, workspace_features=True, geometry_features=True)


def _walks(env, count: int, rng) -> dict[str, torch.Tensor]:
    """``count`` observations of random episodes (states of one assembly repeat), as SB3 hands them over."""
    obs = []
    while len(obs) < count:
        o, info = env.reset(seed=int(rng.integers(1 << 30)))
        obs.append(o)
        for _ in range(env.assembly.num_parts):
            valid = np.flatnonzero(info["action_mask"])
            if not len(valid) or len(obs) >= count:
                break
            o, _, term, _, info = env.step(int(rng.choice(valid)))
            if term:
                break
            obs.append(o)
    stacked = {k: torch.as_tensor(np.stack([o[k] for o in obs])) for k in obs[0]}
    return preprocess_obs(stacked, env.observation_space)


def _assert_same(obs, features, pe, share=True):
    new, first, keys = dense_batch_and_keys(obs, features, pe, share)
    old, old_first = reference_dense_batch(obs, features, pe, share)
    for name in FIELDS:
        torch.testing.assert_close(getattr(new, name), getattr(old, name), atol=0.0, rtol=0.0, msg=name)
    torch.testing.assert_close(first, old_first, atol=0.0, rtol=0.0)
    return new, keys


@pytest.mark.parametrize("count,seed", [(1, 0), (16, 1), (64, 2), (200, 3)])
def test_the_batch_of_random_walks_equals_the_old_conversion(env, count, seed):
    features = rl_network_config().features
    pe = sinusoidal_encoding(range(28), features.pe_dim)
    obs = _walks(env, count, np.random.default_rng(seed))
    batch, keys = _assert_same(obs, features, pe)
    assert len(keys) == batch.x_surface.shape[0]
    if count > 10:
        assert batch.x_surface.shape[0] < count  # states of one assembly shared a graph
    _assert_same(obs, features, pe, share=False)


def test_random_observations_equal_the_old_conversion(env):
    """Arbitrary values (not env observations), with rows that repeat an assembly under another state. (16 rows:
    the old code's float64 keys could differ for equal rows in a trailing partial block of its matrix-vector
    product, splitting one assembly in two graphs; the exact grouping never does.)"""
    rng = torch.Generator().manual_seed(0)
    features = rl_network_config().features
    pe = sinusoidal_encoding(range(28), features.pe_dim)
    base = _walks(env, 12, np.random.default_rng(0))
    obs = {k: v + torch.rand(v.shape, generator=rng) * 0.01 if k in ("surface_relation", "surface_contact",
                                                                      "part_workspace", "surface_workspace") else v
           for k, v in base.items()}
    pick = torch.tensor([0, 1, 2, 0, 0, 5, 1, 7, 8, 2, 10, 11, 0, 3, 4, 4])  # repeats: the same assembly, other flags
    obs = {k: v[pick].clone() for k, v in obs.items()}
    obs["part_features"][3, :, 0] = 1.0 - obs["part_features"][3, :, 0]
    batch, _ = _assert_same(obs, features, pe)
    assert batch.x_surface.shape[0] < len(pick)


def test_groups_are_exact_and_follow_first_appearance(env):
    obs = _walks(env, 40, np.random.default_rng(4))
    first, inverse, keys = assembly_groups(obs)
    assert len(set(keys)) == len(keys) == first.numel()
    assert torch.equal(inverse[first], torch.arange(first.numel()))
    assert bool((first[1:] > first[:-1]).all())
    for i in range(inverse.numel()):
        j = int(first[inverse[i]])
        for k in ("surface_relation", "surface_contact", "part_mask", "surface_part"):
            assert torch.equal(obs[k][i], obs[k][j])
    i = int(first[1])
    changed = {k: v.clone() for k, v in obs.items()}
    changed["surface_contact"][i + 1, 0, 0, 1] += 1e-3  # one value of a state of group 1 differs
    assert int(inverse[i + 1]) == 1  # (the walk's next state is of the same assembly)
    assert assembly_groups(changed)[0].numel() == first.numel() + 1
