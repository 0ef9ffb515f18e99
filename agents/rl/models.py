"""Building the SB3 models of the RL baselines (shared by training and loading)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from agents.model import NetworkConfig, network_config
from agents.rl.config import RLConfig

__all__ = ["rl_network_config", "policy_spec", "build_model", "algorithm_class"]


def rl_network_config(name: str = "compact", level: str = "flat") -> NetworkConfig:
    """The graph network of :class:`~agents.rl.RLConfig` ``network``.

    ``"compact"``: the relational network (relational attention over the part graph that sees which parts
    are placed, geometric inputs) at width 48 with 2 surface blocks, 2 relational layers and 16 pair
    channels (about a quarter of its parameters), because an RL update runs the trunk on every state of
    a rollout several times; ``"small"``: the same at width 32 with 1 surface block and 8 pair channels (about
    a ninth of the relational network's parameters; faster per env step, see ``benchmarks/results/
    rl_schedule_curves*`` for what it learns); ``"relational"`` and ``"thesis"`` are
    :func:`agents.network_config`'s.

    :param level: the level whose graphs it reads (``"flat"`` or ``"frames3d"``: ``FeatureConfig(level=...)``).
    """
    changes = {} if level == "flat" else {"features": {"level": level}}
    if name == "compact":
        return network_config("relational", hidden_channels=48, surface_blocks=2, relation_layers=2,
                              pair_channels=16, **changes)
    if name == "small":
        return network_config("relational", hidden_channels=32, surface_blocks=1, relation_layers=2,
                              pair_channels=8, **changes)
    return network_config(name, **changes)


def algorithm_class(algo: str):
    """The SB3 / sb3-contrib class of ``algo`` (one of :data:`~agents.rl.ALGOS`)."""
    if algo == "ppo":
        from stable_baselines3 import PPO

        return PPO
    if algo == "dqn":
        from stable_baselines3 import DQN

        return DQN
    if algo == "maskable_ppo":
        from sb3_contrib import MaskablePPO

        return MaskablePPO
    from agents.rl.config import ALGOS

    raise ValueError(f"algo={algo!r} is not one of {ALGOS}")


def policy_spec(algo: str, extractor: str, network: NetworkConfig | None, padding_value: float = -1.0):
    """``(policy, policy_kwargs)`` for the SB3 constructor."""
    if extractor == "mlp":
        return "MultiInputPolicy", {}
    from agents.rl.extractor import GraphActorCriticPolicy, GraphDQNPolicy, MaskableGraphActorCriticPolicy

    kwargs: dict[str, Any] = {"features_extractor_kwargs": {"network": network.to_dict()}}
    if algo == "ppo":
        return GraphActorCriticPolicy, kwargs
    if algo == "maskable_ppo":
        return MaskableGraphActorCriticPolicy, kwargs
    return GraphDQNPolicy, dict(kwargs, padding_value=float(padding_value))


def build_model(algo: str, vec_env, config: RLConfig, network: NetworkConfig | None, *,
                padding_value: float = -1.0, for_loading: bool = False):
    """The SB3 model of ``algo`` on ``vec_env`` with ``config``'s hyperparameters.

    :param network: the graph network (None with the MLP extractor).
    :param padding_value: DQN's Q-value of padding slots (the env's failure reward).
    :param for_loading: build for acting (a one-transition DQN replay buffer, a two-step PPO rollout buffer,
        no TensorBoard).
    """
    cls = algorithm_class(algo)
    config = config.resolved(algo)
    policy, policy_kwargs = policy_spec(algo, config.extractor, network, padding_value)
    common: dict[str, Any] = dict(learning_rate=config.learning_rate, gamma=config.gamma, seed=config.seed,
                                  verbose=0, device="cpu", policy_kwargs=policy_kwargs,
                                  tensorboard_log=None if for_loading else config.tensorboard_log)
    if algo == "dqn":
        cfg = replace(config, buffer_size=1) if for_loading else config
        return cls(policy, vec_env, buffer_size=cfg.buffer_size, learning_starts=cfg.learning_starts,
                   batch_size=cfg.batch_size, train_freq=cfg.train_freq,
                   target_update_interval=cfg.target_update_interval,
                   exploration_fraction=cfg.exploration_fraction,
                   exploration_final_eps=cfg.exploration_final_eps, **common)
    # a loaded model acts: a 2-step rollout buffer, whatever the stored n_steps and batch_size (allocating
    # those would cost memory for nothing, and a hostile file could ask for any amount)
    n_steps, batch_size = (2, 2) if for_loading else (config.n_steps, config.batch_size)
    kw: dict[str, Any] = dict(n_steps=n_steps, batch_size=batch_size, n_epochs=config.n_epochs,
                              gae_lambda=config.gae_lambda, clip_range=config.clip_range, ent_coef=config.ent_coef)
    if config.extractor == "graph" and config.minibatch_episodes:
        from agents.rl.buffers import EpisodeRunsDictRolloutBuffer, EpisodeRunsMaskableDictRolloutBuffer

        kw["rollout_buffer_class"] = (EpisodeRunsMaskableDictRolloutBuffer if algo == "maskable_ppo"
                                      else EpisodeRunsDictRolloutBuffer)
    return cls(policy, vec_env, **kw, **common)
