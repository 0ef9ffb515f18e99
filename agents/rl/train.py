"""Training the RL baselines: :func:`train_rl`.

Episodes come from a train set of assemblies and the learning curve is measured on a separate, held-out
set (``train_rl(algo, train, eval_assemblies=test)``), so RL is always evaluated on assemblies it has not
trained on. Both sets can be expert-dataset records, whose stored validity tables make resets cheap (no
MuJoCo: :mod:`asp_gym.episodes`). The envs are :mod:`agents.rl.envs`', the curve is
:mod:`agents.rl.tracker`'s, the evaluation :func:`agents.rl.evaluation.evaluate_rl`.
"""

from __future__ import annotations

import contextlib
import os
import random
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import torch

from agents.model_config import NetworkConfig
from agents.rl.config import ALGOS, RLConfig
from agents.rl.envs import filter_wrapper, make_vec_env, probe_env, training_env_kwargs
from agents.rl.evaluation import evaluate_rl
from agents.rl.policy import ENV_OPTIONS, RLPolicy
from agents.runtime import torch_threads
from agents.size_guard import check_rl_buffers
from asp_gym.overrides import with_changes

__all__ = ["train_rl", "load_init_policy", "evaluate_rl", "make_vec_env"]


# ------------------------------------------------------------------------------------------ training
def load_init_policy(init_from):
    """The :class:`~agents.BCPolicy` of ``init_from`` (a policy or a checkpoint path)."""
    from agents.bc_policy import BCPolicy

    if isinstance(init_from, BCPolicy):
        return init_from
    if isinstance(init_from, (str, bytes)) or hasattr(init_from, "__fspath__"):
        return BCPolicy.load(init_from)
    raise TypeError(f"init_from: expected a BCPolicy or a BC checkpoint path, got {type(init_from).__name__}")


@contextlib.contextmanager
def _global_rng_kept() -> Iterator[None]:
    """SB3 seeds Python's, numpy's and torch's global generators; give the caller's state back after."""
    py, npst = random.getstate(), np.random.get_state()
    with torch.random.fork_rng(devices=[]):
        try:
            yield
        finally:
            random.setstate(py)
            np.random.set_state(npst)


def _eval_subset(items: Sequence, k: int | None) -> list:
    items = list(items)
    if k is None or k >= len(items):
        return items
    idx = np.unique(np.linspace(0, len(items) - 1, k).round().astype(int))
    return [items[i] for i in idx]


def train_rl(
    algo: str,
    assemblies: Sequence | None = None,
    *,
    eval_assemblies: Sequence | None = None,
    env_kwargs: dict[str, Any] | None = None,
    init_from=None,
    feasibility_filter: Callable | None = None,
    config: RLConfig | None = None,
    callback=None,
    out=None,
    **changes: Any,
) -> RLPolicy:
    """Train an RL baseline on ``AssemblySeq-v0`` and return it as a policy.

    :param algo: ``"maskable_ppo"`` (sb3-contrib, acts among the env's valid actions), ``"ppo"`` or
        ``"dqn"`` (SB3; an invalid action ends the episode with the failure reward).
    :param assemblies: the training episodes' assemblies (e.g. ``experts.load_dataset(path).split(...)[0]``:
        records with their validity tables, so resets run no MuJoCo); None: ``env_kwargs`` decide (the
        default generator, or ``pool_size``).
    :param eval_assemblies: held-out assemblies for the learning curve and the final evaluation (one
        greedy episode each, at most ``config.eval_episodes`` of them); None: no evaluation.
    :param env_kwargs: further ``AssemblySeq-v0`` arguments (robot, rewards, sizes); the observation
        options the encoder needs are added.
    :param init_from: a :class:`~agents.BCPolicy` or BC checkpoint path: the graph extractor takes its
        network (architecture and weights) and the per-part action head its head (PPO / MaskablePPO).
    :param feasibility_filter: a scorer ``Assembly -> float`` (with ``.threshold``; e.g.
        ``agents.fit_feasibility(...)``): training episodes go through
        ``asp_gym.wrappers.FeasibilityFilter(env, scorer)``, which rejects predicted-infeasible assemblies.
    :param config: the other options (:class:`~agents.rl.RLConfig`).
    :param callback: an extra SB3 callback.
    :param out: optional policy file: checked before any work, written when training ends
        (:meth:`RLPolicy.save`).
    :param changes: fields of ``config`` to replace (:func:`asp_gym.with_changes`), e.g.
        ``total_timesteps=200_000, extractor="mlp", seed=1``.
    :return: the trained :class:`~agents.rl.RLPolicy`; ``train_info["curve"]`` holds the held-out learning
        curve (env steps, training wall time, success / dead-end / invalid rates, and the training episodes
        and successes so far).
    :raises ValueError: for an unknown algorithm or option, ``init_from`` with the MLP extractor, or a BC
        policy trained for another robot.
    """
    if algo not in ALGOS:
        raise ValueError(f"train_rl: algo={algo!r} is not one of {ALGOS}")
    cfg = with_changes(config or RLConfig(), changes, where="train_rl").resolved(algo)
    if out is not None:
        out = _checked_out(out, assemblies, eval_assemblies, init_from)  # before any expensive work
    bc = load_init_policy(init_from) if init_from is not None else None
    network = _network(cfg, bc)
    train_kw = training_env_kwargs(env_kwargs, assemblies, cfg, network)
    wrapper = filter_wrapper(feasibility_filter) if feasibility_filter is not None else None
    probe = probe_env(train_kw)
    if bc is not None:
        bc.check_robot(probe.robot, where="training env")
    eval_items = _eval_subset(eval_assemblies, cfg.eval_episodes) if eval_assemblies is not None else None
    cfg = replace(cfg, n_envs=cfg.n_envs or (16 if cfg.vec_env == "dummy" else max(1, len(_cpus()))))
    check_rl_buffers(algo, cfg, cfg.n_envs, probe.observation_space)  # before any env or buffer is made
    with torch_threads(cfg.num_threads), _global_rng_kept():
        policy, tracker = _learn(algo, cfg, network, bc, train_kw, wrapper, probe, eval_items, callback)
    policy.model.policy.set_training_mode(False)
    policy.train_info = {
        "algo": algo, "extractor": cfg.extractor, "init_from_bc": bc is not None,
        "network": network.to_dict() if network is not None else None,
        "num_train_assemblies": len(assemblies) if assemblies is not None else None,
        "num_eval_assemblies": len(eval_items) if eval_items is not None else 0,
        "feasibility_filter": feasibility_filter is not None, **tracker.summary(),
    }
    if out is not None:
        policy.save(out)
    return policy


def _network(cfg: RLConfig, bc) -> NetworkConfig | None:
    """The graph network to train (the BC policy's, or ``cfg.network``), None for the MLP extractor."""
    if bc is not None and cfg.extractor != "graph":
        raise ValueError("train_rl: init_from needs extractor='graph' (BC weights are a graph network's)")
    if cfg.extractor != "graph":
        return None
    from agents.rl.models import rl_network_config

    return bc.model.config if bc is not None else rl_network_config(cfg.network)


def _checked_out(out, assemblies, eval_assemblies, init_from):
    """The checked output file of ``train_rl(out=...)``: never one of its inputs."""
    from agents.checkpoint import check_output_file

    sources = [getattr(assemblies, "path", None), getattr(eval_assemblies, "path", None)]
    if isinstance(init_from, (str, os.PathLike)):
        sources.append(init_from)  # the BC checkpoint it starts from is never overwritten
    return check_output_file(out, "RL policy file", inputs=sources)


def _learn(algo: str, cfg: RLConfig, network, bc, train_kw: dict[str, Any], wrapper, probe, eval_items,
           callback):
    """Build the vector env and the model, run ``learn``; ``(policy, tracker)``."""
    from agents.rl.models import build_model
    from agents.rl.tracker import Tracker

    env_options = {k: getattr(probe, k) for k in ENV_OPTIONS}
    vec = make_vec_env(train_kw, cfg.n_envs, cfg.vec_env, wrapper)
    try:
        model = build_model(algo, vec, cfg, network, padding_value=probe.reward_failure)
        if bc is not None:
            _load_bc_weights(model, bc)
        policy = RLPolicy(model, algo, cfg, network=network, env_options=env_options, robot=probe.robot)
        tracker = Tracker(policy, eval_items, dict(train_kw, robot=probe.robot), cfg)
        callbacks = [tracker] + ([callback] if callback is not None else [])
        model.learn(total_timesteps=cfg.total_timesteps, callback=callbacks,
                    tb_log_name=f"{algo}_{cfg.extractor}", progress_bar=False)
        tracker.finish()
    finally:
        vec.close()
    return policy, tracker


def _cpus() -> set[int]:
    return os.sched_getaffinity(0)


def _load_bc_weights(model, bc) -> None:
    """Copy the BC network into every graph extractor of ``model`` and its head into the action head."""
    from agents.rl.extractor import GraphFeaturesExtractor, PartActorCritic

    state = bc.model.state_dict()
    head = bc.model.head.state_dict()
    found = 0
    for module in model.policy.modules():
        if isinstance(module, GraphFeaturesExtractor):
            module.network.load_state_dict(state, strict=True)
            found += 1
        elif isinstance(module, PartActorCritic):
            module.actor.load_state_dict(head, strict=True)
    if not found:
        raise ValueError("init_from: the model has no graph extractor to take the BC weights")
    if hasattr(model.policy, "q_net_target"):  # DQN: the target starts equal to the online network
        model.policy.q_net_target.load_state_dict(model.policy.q_net.state_dict())


