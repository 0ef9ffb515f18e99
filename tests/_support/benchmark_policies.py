"""Policies for the benchmark tests, importable as ``benchmark_policies:NAME`` (``asp-gym benchmark --policy``).

* :class:`FirstValidPart` -- the README's example policy, as written there (a test checks the text);
* :class:`FirstFreeScored` -- knows nothing of validity: acts on the first unplaced part and gives every
  unplaced part the same probability 0.9 (so a model-only search allows every unplaced part);
* :func:`seeded_trainer` -- a trainer ``f(train, val, seed=...)`` whose policy is :class:`SeededScores`, a
  different fixed random preference per seed;
* ``NOT_A_POLICY`` -- a value that is neither a policy nor callable.
"""

from __future__ import annotations

import numpy as np

NOT_A_POLICY = 42
CALLS: list[dict] = []  # what seeded_trainer was called with, for the tests


class FirstValidPart:                                  # a policy: act(obs, info) -> part index
    def act(self, obs, info):
        valid = np.flatnonzero(info["action_mask"])    # the env's valid actions (np.int8 mask)
        return int(valid[0]) if len(valid) else 0      # obs: the padded assembly graph (see below)


def _free(obs) -> np.ndarray:
    return np.asarray(obs["part_mask"]).astype(bool) & (np.asarray(obs["part_features"])[:, 0] < 0.5)


class FirstFreeScored:
    def act(self, obs, info):
        free = np.flatnonzero(_free(obs))
        return int(free[0]) if len(free) else 0

    def probabilities(self, obs, states, masks):
        return np.where(np.asarray(masks, bool), 0.9, 0.0)


class SeededScores:
    """Prefers the parts in a fixed random order drawn from ``seed`` (probabilities 0.2-0.9)."""

    def __init__(self, seed: int, slots: int = 24) -> None:
        self.seed = seed
        self.scores = np.random.default_rng(seed).uniform(0.2, 0.9, slots)

    def act(self, obs, info):
        free = _free(obs)
        s = np.where(free, self.scores[: len(free)], -1.0)
        return int(np.argmax(s))

    def probabilities(self, obs, states, masks):
        m = np.asarray(masks, bool)
        return np.where(m, self.scores[: m.shape[1]][None, :], 0.0)


def seeded_trainer(train, val, seed=0):
    CALLS.append({"train": len(train), "val": len(val), "seed": seed})
    return SeededScores(seed)
