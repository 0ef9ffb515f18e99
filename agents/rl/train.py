"""Training the RL baselines: :func:`train_rl`, on the level of its assemblies (``AssemblySeq-v0`` for flat ones,
``AssemblySeq3D-v0`` for 3D ones, the graph extractor then reading the 3D graph).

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
from typing import Any

import numpy as np
import torch

from agents.model_config import NetworkConfig
from agents.rl.config import ALGOS, RLConfig
from agents.rl.envs import filter_wrapper, make_vec_env, probe_env, training_env_kwargs
from agents.rl.evaluation import evaluate_rl
from agents.rl.inputs3d import GraphInputs3D, items_level
from agents.rl.policy import RLPolicy, env_options_of
from agents.runtime import torch_threads
from agents.size_guard import check_rl_buffers
from asp_gym.overrides import with_changes

__all__ = ["train_rl", "load_init_policy", "evaluate_rl", "make_vec_env", "silent_logger"]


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
    """Train an RL baseline on ``AssemblySeq-v0`` (flat assemblies) or ``AssemblySeq3D-v0`` (3D ones, issue 21)
    and return it as a policy.

    The level comes from the assemblies (records' ``assembly.level``; no assemblies: the flat level); on the 3D
    level the graph network reads the 3D graph (``FeatureConfig(level="frames3d")``, the inputs behaviour cloning
    reads, :mod:`agents.rl.inputs3d`) and the MLP the 3D observation.

    :param algo: ``"maskable_ppo"`` (sb3-contrib, acts among the env's valid actions), ``"ppo"`` or
        ``"dqn"`` (SB3; an invalid action ends the episode with the failure reward).
    :param assemblies: the training episodes' assemblies (e.g. ``experts.load_dataset(path).split(...)[0]``:
        records with their validity tables, so resets run no MuJoCo); None: ``env_kwargs`` decide (the
        default generator, or ``pool_size``).
    :param eval_assemblies: held-out assemblies for the learning curve and the final evaluation (one
        greedy episode each, at most ``config.eval_episodes`` of them); None: no evaluation.
    :param env_kwargs: further env arguments (robot, rewards, sizes; ``hold_budget`` on the 3D level); the
        observation options the encoder needs are added.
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
    :raises ValueError: for an unknown algorithm or option, ``init_from`` with the MLP extractor, a BC
        policy trained for another robot or level, or held-out assemblies of another level.
    """
    if algo not in ALGOS:
        raise ValueError(f"train_rl: algo={algo!r} is not one of {ALGOS}")
    cfg = with_changes(config or RLConfig(), changes, where="train_rl").resolved(algo, len(_cpus()))
    if out is not None:
        out = _checked_out(out, assemblies, eval_assemblies, init_from)  # before any expensive work
    level = _level(assemblies, eval_assemblies)
    bc = load_init_policy(init_from) if init_from is not None else None
    network = _network(cfg, bc, level)
    train_kw = training_env_kwargs(env_kwargs, assemblies, cfg, network, level)
    wrapper = filter_wrapper(feasibility_filter) if feasibility_filter is not None else None
    probe = probe_env(train_kw, level)
    if probe.episode_pool is not None:  # every training env draws from (and caches in) the probe's pool
        train_kw["assemblies"] = probe.episode_pool
    if bc is not None:
        bc.check_robot(probe.robot, where="training env")
    eval_items = _eval_subset(eval_assemblies, cfg.eval_episodes) if eval_assemblies is not None else None
    space = GraphInputs3D(probe).observation_space if level == "frames3d" and network is not None else \
        probe.observation_space  # the observations the buffers hold (the 3D graph's inputs included)
    check_rl_buffers(algo, cfg, cfg.n_envs, space)  # before any env or buffer is made
    with torch_threads(cfg.num_threads), _global_rng_kept():
        policy, tracker = _learn(algo, cfg, network, bc, train_kw, wrapper, probe, eval_items, callback, level)
    policy.model.policy.set_training_mode(False)
    policy.train_info = {
        "algo": algo, "extractor": cfg.extractor, "init_from_bc": bc is not None, "level": level,
        "network": network.to_dict() if network is not None else None,
        "num_train_assemblies": len(assemblies) if assemblies is not None else None,
        "num_eval_assemblies": len(eval_items) if eval_items is not None else 0,
        "feasibility_filter": feasibility_filter is not None, **tracker.summary(),
    }
    if out is not None:
        policy.save(out)
    return policy


def _level(assemblies, eval_assemblies) -> str:
    """The level of the training assemblies (flat without any); the held-out ones must be of the same."""
    level = items_level(assemblies)
    eval_level = items_level(eval_assemblies, "train_rl eval_assemblies") if eval_assemblies else level
    if eval_level != level:
        raise ValueError(f"train_rl: the training assemblies are of the {level!r} level, eval_assemblies of "
                         f"{eval_level!r}; evaluate on assemblies of the training level")
    return level


def _network(cfg: RLConfig, bc, level: str = "flat") -> NetworkConfig | None:
    """The graph network to train (the BC policy's, or ``cfg.network`` reading ``level``'s graphs), None for the
    MLP extractor."""
    if bc is not None and cfg.extractor != "graph":
        raise ValueError("train_rl: init_from needs extractor='graph' (BC weights are a graph network's)")
    if cfg.extractor != "graph":
        return None
    from agents.rl.models import rl_network_config

    if bc is None:
        return rl_network_config(cfg.network, level)
    if bc.model.config.features.level != level:
        raise ValueError(f"train_rl: init_from is a BC policy of the {bc.model.config.features.level!r} level, the "
                         f"training assemblies are {level!r}; start from a BC policy trained on a {level} dataset")
    return bc.model.config


def _checked_out(out, assemblies, eval_assemblies, init_from):
    """The checked output file of ``train_rl(out=...)``: never one of its inputs."""
    from agents.checkpoint import check_output_file

    sources = [getattr(assemblies, "path", None), getattr(eval_assemblies, "path", None)]
    if isinstance(init_from, (str, os.PathLike)):
        sources.append(init_from)  # the BC checkpoint it starts from is never overwritten
    return check_output_file(out, "RL policy file", inputs=sources)


def _learn(algo: str, cfg: RLConfig, network, bc, train_kw: dict[str, Any], wrapper, probe, eval_items,
           callback, level: str = "flat"):
    """Build the vector env and the model, run ``learn``; ``(policy, tracker)``."""
    from agents.rl.models import build_model
    from agents.rl.tracker import Tracker

    env_options = {k: getattr(probe, k) for k in env_options_of(level)}
    vec = make_vec_env(train_kw, cfg.n_envs, cfg.vec_env, wrapper, level=level,
                       graph_inputs=level == "frames3d" and network is not None)
    try:
        model = build_model(algo, vec, cfg, network, padding_value=probe.reward_failure)
        if cfg.tensorboard_log is None:
            model.set_logger(silent_logger())  # SB3's default makes an empty /tmp/SB3-<date> folder per learn
        if bc is not None:
            _load_bc_weights(model, bc)
        policy = RLPolicy(model, algo, cfg, network=network, env_options=env_options, robot=probe.robot,
                          level=level)
        tracker = Tracker(policy, eval_items, dict(train_kw, robot=probe.robot), cfg)
        callbacks = [tracker] + ([callback] if callback is not None else [])
        model.learn(total_timesteps=cfg.total_timesteps, callback=callbacks,
                    tb_log_name=f"{algo}_{cfg.extractor}", progress_bar=False)
        tracker.finish()
    finally:
        vec.close()
    return policy, tracker


def silent_logger():
    """An SB3 logger that records (callbacks may read it) and writes nowhere: no folder, no output."""
    from stable_baselines3.common.logger import Logger

    return Logger(folder=None, output_formats=[])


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


