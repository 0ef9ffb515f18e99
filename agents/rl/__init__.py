"""RL baselines on ``AssemblySeq-v0`` and, for 3D datasets, ``AssemblySeq3D-v0`` (the level comes from the
assemblies): stable-baselines3 PPO and DQN, sb3-contrib MaskablePPO, with an MLP or the Graph Assembly Network as
the observation encoder::

    import experts, agents

    train, test = experts.load_dataset("runs/data/default20k").feasible_only().split((0.9, 0.1), seed=0)
    rl = agents.train_rl("maskable_ppo", train, eval_assemblies=test, total_timesteps=200_000)
    rl.train_info["curve"]                       # held-out success / dead-end rate vs env steps
    rl.save("runs/rl/mppo.pt"); rl = agents.RLPolicy.load("runs/rl/mppo.pt")
    agents.evaluate(rl, env, assemblies=test)    # rl.act(obs, info), like any policy

* :mod:`agents.rl.config` -- :class:`RLConfig` (API, CLI and benchmark);
* :mod:`agents.rl.extractor` -- :class:`GraphFeaturesExtractor` (the BC network's trunk on the padded
  observation) and the policies with per-part logits / Q-values;
* :mod:`agents.rl.train` -- :func:`train_rl`; :mod:`agents.rl.envs` (its vector envs; :mod:`agents.rl.vec_env`),
  :mod:`agents.rl.tracker` (its learning curve), :mod:`agents.rl.evaluation` -- :func:`evaluate_rl`
  (batched held-out episodes);
* :mod:`agents.rl.inputs3d` -- the 3D graph's inputs the training envs add (:class:`GraphInputs3D`),
  :mod:`agents.rl.inputs` -- a model's observation from any env observation of its level;
* :mod:`agents.rl.obs_batch` -- padded observations as the network's dense batch, one graph per assembly;
  :mod:`agents.rl.shared_cache` -- the graph network's state-independent layers cached per assembly
  during inference;
* :mod:`agents.rl.policy` -- :class:`RLPolicy` (acting, per-part probabilities, safe checkpoints);
* :class:`SearchAgent` (re-exported from :mod:`agents.search_agent`): any policy with per-part
  probabilities (BC or RL) ordering the planner's depth-first search;
* :mod:`agents.rl.cli` -- ``asp-gym rl train|evaluate``.

The names load on first use: the ``asp-gym`` command registers ``rl`` without importing PyTorch
Geometric or stable-baselines3.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from agents._lazy import lazy_exports

if TYPE_CHECKING:  # the static view of the lazy names below
    from agents.rl.config import ALGOS, EXTRACTORS, RL_NETWORKS, VEC_ENVS, RLConfig
    from agents.rl.envs import make_vec_env
    from agents.rl.evaluation import evaluate_rl
    from agents.rl.extractor import (
        GraphActorCriticPolicy,
        GraphDQNPolicy,
        GraphFeaturesExtractor,
        MaskableGraphActorCriticPolicy,
        dense_batch_from_obs,
    )
    from agents.rl.inputs3d import GraphInputs3D
    from agents.rl.models import rl_network_config
    from agents.rl.policy import RLPolicy
    from agents.rl.train import train_rl
    from agents.search_agent import DEFAULT_AGENT_SEARCH, SearchAgent

__all__ = [
    "RLConfig",
    "ALGOS",
    "EXTRACTORS",
    "VEC_ENVS",
    "RL_NETWORKS",
    "GraphFeaturesExtractor",
    "GraphActorCriticPolicy",
    "MaskableGraphActorCriticPolicy",
    "GraphDQNPolicy",
    "dense_batch_from_obs",
    "rl_network_config",
    "RLPolicy",
    "SearchAgent",
    "DEFAULT_AGENT_SEARCH",
    "train_rl",
    "evaluate_rl",
    "make_vec_env",
    "GraphInputs3D",
]

# name -> module that defines it; the module is imported on first use (agents/_lazy.py)
_EXPORTS = {
    "RLConfig": "agents.rl.config",
    "ALGOS": "agents.rl.config",
    "EXTRACTORS": "agents.rl.config",
    "VEC_ENVS": "agents.rl.config",
    "RL_NETWORKS": "agents.rl.config",
    "GraphFeaturesExtractor": "agents.rl.extractor",
    "GraphActorCriticPolicy": "agents.rl.extractor",
    "MaskableGraphActorCriticPolicy": "agents.rl.extractor",
    "GraphDQNPolicy": "agents.rl.extractor",
    "dense_batch_from_obs": "agents.rl.obs_batch",
    "rl_network_config": "agents.rl.models",
    "RLPolicy": "agents.rl.policy",
    "SearchAgent": "agents.search_agent",
    "DEFAULT_AGENT_SEARCH": "agents.search_agent",
    "train_rl": "agents.rl.train",
    "evaluate_rl": "agents.rl.evaluation",
    "make_vec_env": "agents.rl.envs",
    "GraphInputs3D": "agents.rl.inputs3d",
}


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
