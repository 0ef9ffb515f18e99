"""PPO rollout buffers whose minibatches are runs of consecutive steps of one env.

Consecutive steps of one env are mostly states of one episode, hence of one assembly; in such a
minibatch the graph extractor groups the states by assembly and runs the network's state-independent
layers once per assembly (:func:`agents.rl.extractor.dense_batch_from_obs`), several times less work than
for a uniformly shuffled minibatch. The runs themselves are shuffled (with SB3's global numpy RNG, which
the algorithm seeds, like SB3's own buffers), so every sample is still used once per epoch.
"""

from __future__ import annotations

import numpy as np
from sb3_contrib.common.maskable.buffers import MaskableDictRolloutBuffer
from stable_baselines3.common.buffers import DictRolloutBuffer

__all__ = ["RUN_LENGTH", "EpisodeRunsDictRolloutBuffer", "EpisodeRunsMaskableDictRolloutBuffer", "run_permutation"]

RUN_LENGTH = 16
"""Consecutive steps per run (about three to four episodes of a 3-7 part mix)."""


def run_permutation(total: int, run: int) -> np.ndarray:
    """A permutation of ``range(total)`` made of the runs ``[k * run, (k + 1) * run)`` in random order."""
    starts = np.random.permutation(np.arange(0, total, run))
    return np.concatenate([np.arange(s, min(s + run, total)) for s in starts])


class _RunsMixin:
    _flat_names: tuple[str, ...] = ("actions", "values", "log_probs", "advantages", "returns")

    def get(self, batch_size: int | None = None):
        assert self.full, "the rollout buffer is not full"
        if not self.generator_ready:
            for key, obs in self.observations.items():
                self.observations[key] = self.swap_and_flatten(obs)
            for name in self._flat_names:
                self.__dict__[name] = self.swap_and_flatten(self.__dict__[name])
            self.generator_ready = True
        total = self.buffer_size * self.n_envs
        indices = run_permutation(total, RUN_LENGTH)
        batch_size = total if batch_size is None else batch_size
        for start in range(0, total, batch_size):
            yield self._get_samples(indices[start: start + batch_size])


class EpisodeRunsDictRolloutBuffer(_RunsMixin, DictRolloutBuffer):
    """SB3's ``DictRolloutBuffer`` with minibatches of consecutive-step runs (see the module docstring)."""


class EpisodeRunsMaskableDictRolloutBuffer(_RunsMixin, MaskableDictRolloutBuffer):
    """sb3-contrib's ``MaskableDictRolloutBuffer`` with minibatches of consecutive-step runs."""

    _flat_names = ("actions", "values", "log_probs", "advantages", "returns", "action_masks")
