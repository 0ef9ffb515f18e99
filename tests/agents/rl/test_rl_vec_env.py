"""The lean in-process vector env: what SB3's DummyVecEnv gives, step for step, without its deep copies."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv
from toys import synthetic_table, toy_assemblies

from agents.rl.envs import _EnvFactory, make_vec_env
from agents.rl.vec_env import LeanDummyVecEnv
from asp_gym.episodes import PooledAssembly


def _equal(a, b) -> bool:
    if isinstance(a, dict):  # (Monitor's episode summary carries its wall-clock time "t")
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a if k != "t")
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


def test_lean_vec_env_steps_as_dummy_vec_env():
    items = [PooledAssembly(a, synthetic_table(a, 0)) for a in toy_assemblies()]
    kw = {"assemblies": items, "workspace_features": True, "geometry_features": True}
    envs = [cls([_EnvFactory(kw, None) for _ in range(4)]) for cls in (DummyVecEnv, LeanDummyVecEnv)]
    for e in envs:
        e.seed(3)
    obs = [e.reset() for e in envs]
    assert _equal(*obs)
    rng = np.random.default_rng(0)
    dones = 0
    for _ in range(40):
        actions = rng.integers(0, 7, size=4)  # invalid actions too: failures end episodes
        out = [e.step(actions) for e in envs]
        (o1, r1, d1, i1), (o2, r2, d2, i2) = out
        assert _equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
        assert len(i1) == len(i2) and all(_equal(a, b) for a, b in zip(i1, i2, strict=True))
        assert all(a is not b for a, b in zip(i2, envs[1].buf_infos, strict=True))  # copies, not the env's dicts
        dones += int(d1.sum())
    assert dones > 10  # the episodes ended and restarted (terminal observations compared)
    assert isinstance(make_vec_env(kw, 2), LeanDummyVecEnv)
