"""The in-process vector env of the RL baselines: SB3's ``DummyVecEnv`` without the deep copy of the infos."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

__all__ = ["LeanDummyVecEnv"]


class LeanDummyVecEnv(DummyVecEnv):
    """SB3's ``DummyVecEnv`` whose ``step`` hands back a shallow copy of each env's info instead of a deep copy of
    all of them: the envs build a fresh info dict at every step and nothing downstream changes its values (the
    deep copy of 16 infos, terminal observations included, cost about 0.05 ms per env step, a tenth of a
    rollout's time). Observations, rewards, dones, resets and info values are ``DummyVecEnv``'s."""

    def step_wait(self):
        for i, env in enumerate(self.envs):
            obs, self.buf_rews[i], terminated, truncated, info = env.step(self.actions[i])
            self.buf_dones[i] = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated  # SB3's VecEnv convention
            if self.buf_dones[i]:  # the final observation goes in the info, the env restarts
                info["terminal_observation"] = obs
                obs, self.reset_infos[i] = env.reset()
            self.buf_infos[i] = info
            self._save_obs(i, obs)
        return (self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones),
                [dict(info) for info in self.buf_infos])
