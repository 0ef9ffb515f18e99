"""Training the RL baselines: :func:`train_rl`, and the batched held-out evaluation behind its learning
curves (:func:`evaluate_rl`).

Episodes come from a train set of assemblies and the learning curve is measured on a separate, held-out
set (``train_rl(algo, train, eval_assemblies=test)``), so RL is always evaluated on assemblies it has not
trained on. Both sets can be expert-dataset records, whose stored validity tables make resets cheap (no
MuJoCo: :mod:`asp_gym.episodes`).
"""

from __future__ import annotations

import contextlib
import os
import random
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

from agents.evaluation import EpisodeStats
from agents.model import NetworkConfig
from agents.rl.config import ALGOS, RLConfig
from agents.rl.policy import ENV_OPTIONS, RLPolicy
from agents.runtime import torch_threads
from agents.size_guard import check_rl_buffers

__all__ = ["train_rl", "evaluate_rl", "make_vec_env", "load_init_policy"]

ENV_ID = "AssemblySeq-v0"


# ------------------------------------------------------------------------------------------ evaluation
def evaluate_rl(policy, assemblies: Sequence, *, env_kwargs: dict[str, Any] | None = None,
                batch_size: int = 256) -> EpisodeStats:
    """One greedy episode per assembly, stepped in lockstep so the policy acts on batches.

    Gives the same episodes as :func:`agents.evaluate` with ``assemblies=`` (deterministic policies), in a
    fraction of the time for a network policy.

    :param policy: an :class:`~agents.rl.RLPolicy` (or any object with ``act_batch(observations, infos)``
        or ``act(obs, info)``).
    :param assemblies: the episodes' assemblies (or records with their tables).
    :param env_kwargs: ``AssemblySeq-v0`` arguments (observation options; ``assemblies`` is ignored).
    :param batch_size: episodes stepped together.
    """
    from asp_gym.envs.assembly_seq import AssemblySeqEnv

    items = list(assemblies)
    kw = {k: v for k, v in (env_kwargs or {}).items() if k not in ("assemblies", "pool_size", "pool_workers",
                                                                   "pool_seed", "render_mode")}
    t0 = time.perf_counter()
    envs = [AssemblySeqEnv(**kw) for _ in range(min(batch_size, len(items)))]
    act_batch = getattr(policy, "act_batch", None)
    queue = iter(range(len(items)))
    active: dict[int, tuple[int, dict, dict]] = {}  # env slot -> (item index, obs, info)
    steps = [0] * len(items)
    outcome: list[tuple[int, bool, str | None]] = [None] * len(items)  # type: ignore[list-item]
    act_time, act_calls = 0.0, 0

    def start(slot: int) -> None:
        i = next(queue, None)
        if i is None:
            return
        obs, info = envs[slot].reset(options={"assembly": items[i]})
        active[slot] = (i, obs, info)

    for slot in range(len(envs)):
        start(slot)
    while active:
        slots = sorted(active)
        ta = time.perf_counter()
        if callable(act_batch):
            actions = act_batch([active[s][1] for s in slots], [active[s][2] for s in slots])
        else:
            actions = [policy.act(active[s][1], active[s][2]) for s in slots]
        act_time += time.perf_counter() - ta
        act_calls += 1
        for s, a in zip(slots, actions, strict=True):
            i = active[s][0]
            obs, _, term, trunc, info = envs[s].step(int(a))
            steps[i] += 1
            if term or trunc:
                failure = info.get("failure") or (None if info.get("is_success") else "truncated")
                outcome[i] = (int(info["num_parts"]), bool(info.get("is_success")), failure)
                del active[s]
                start(s)
            else:
                active[s] = (i, obs, info)
    return _episode_stats(outcome, steps, time.perf_counter() - t0, 1000.0 * act_time / max(act_calls, 1))


def _episode_stats(outcome, steps, seconds: float, act_ms: float) -> EpisodeStats:
    k = max(len(outcome), 1)
    per: dict[int, Counter] = {}
    failures: Counter[str] = Counter()
    for n, ok, failure in outcome:
        c = per.setdefault(n, Counter())
        c["episodes"] += 1
        if ok:
            c["success"] += 1
        else:
            failures[failure or "unknown"] += 1
            c["dead_end" if failure == "dead_end" else "invalid"] += 1
    tot = sum(per.values(), Counter())
    by_size = {n: {"episodes": c["episodes"], "success_rate": c["success"] / c["episodes"],
                   "dead_end_rate": c["dead_end"] / c["episodes"], "invalid_rate": c["invalid"] / c["episodes"]}
               for n, c in sorted(per.items())}
    return EpisodeStats(episodes=len(outcome), success_rate=tot["success"] / k, dead_end_rate=tot["dead_end"] / k,
                        invalid_rate=tot["invalid"] / k, mean_steps=sum(steps) / k, failures=dict(failures),
                        by_size=by_size, seconds=seconds, mean_act_ms=act_ms)


# ------------------------------------------------------------------------------------------ envs
def make_vec_env(env_kwargs: dict[str, Any], n_envs: int, vec_env: str = "dummy",
                 wrapper: Callable | None = None):
    """An SB3 vector env of ``n_envs`` ``AssemblySeq-v0`` envs (each in a ``Monitor``).

    :param env_kwargs: the envs' arguments (``gym.make`` adds the registered ``TimeLimit``).
    :param vec_env: ``"dummy"`` (in this process) or ``"subproc"`` (``SubprocVecEnv``, ``spawn``);
        one env always gives a ``DummyVecEnv``.
    :param wrapper: optional ``wrapper(env) -> env`` applied inside each env (e.g. a FeasibilityFilter).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [_EnvFactory(env_kwargs, wrapper) for _ in range(n_envs)]
    if vec_env == "subproc" and n_envs > 1:
        return SubprocVecEnv(fns, start_method="spawn")
    return DummyVecEnv(fns)


class _EnvFactory:
    """A picklable env constructor (SubprocVecEnv sends it to its workers)."""

    def __init__(self, env_kwargs: dict[str, Any], wrapper: Callable | None) -> None:
        self.env_kwargs, self.wrapper = env_kwargs, wrapper

    def __call__(self):
        from stable_baselines3.common.monitor import Monitor

        import asp_gym  # noqa: F401  (registers the env in a fresh worker process)

        env = gym.make(ENV_ID, **self.env_kwargs)
        if self.wrapper is not None:
            env = self.wrapper(env)
        return Monitor(_LeanInfo(env))


class _LeanInfo(gym.Wrapper):
    """Drops ``info["assembly"]`` in training envs: SB3 policies do not read it, and SB3's vector envs
    deep-copy every info at every step."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        info.pop("assembly", None)
        return obs, info

    def step(self, action):
        obs, reward, term, trunc, info = self.env.step(action)
        info.pop("assembly", None)
        return obs, reward, term, trunc, info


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
    total_timesteps: int | None = None,
    n_envs: int | None = None,
    seed: int | None = None,
    extractor: str | None = None,
    init_from=None,
    feasibility_filter: Callable | None = None,
    config: RLConfig | None = None,
    callback=None,
    out=None,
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
    :param total_timesteps: shortcut for ``config.total_timesteps``.
    :param n_envs: shortcut for ``config.n_envs``.
    :param seed: shortcut for ``config.seed``.
    :param extractor: shortcut for ``config.extractor`` (``"graph"`` or ``"mlp"``).
    :param init_from: a :class:`~agents.BCPolicy` or BC checkpoint path: the graph extractor takes its
        network (architecture and weights) and the per-part action head its head (PPO / MaskablePPO).
    :param feasibility_filter: a scorer ``Assembly -> float`` (with ``.threshold``; e.g.
        ``agents.fit_feasibility(...)``): training episodes go through
        ``asp_gym.wrappers.FeasibilityFilter(env, scorer)``, which rejects predicted-infeasible assemblies.
    :param config: the other options (:class:`~agents.rl.RLConfig`).
    :param callback: an extra SB3 callback.
    :param out: optional policy file: checked before any work, written when training ends
        (:meth:`RLPolicy.save`).
    :return: the trained :class:`~agents.rl.RLPolicy`; ``train_info["curve"]`` holds the held-out learning
        curve (env steps, training wall time, success / dead-end / invalid rates, and the training episodes
        and successes so far).
    :raises ValueError: for an unknown algorithm or option, ``init_from`` with the MLP extractor, or a BC
        policy trained for another robot.
    """
    if algo not in ALGOS:
        raise ValueError(f"train_rl: algo={algo!r} is not one of {ALGOS}")
    if out is not None:
        from agents.checkpoint import check_output_file

        sources = [getattr(assemblies, "path", None), getattr(eval_assemblies, "path", None)]
        if isinstance(init_from, (str, os.PathLike)):
            sources.append(init_from)  # the BC checkpoint it starts from is never overwritten
        out = check_output_file(out, "RL policy file", inputs=sources)  # before any expensive work
    cfg = config or RLConfig()
    changes = {k: v for k, v in (("total_timesteps", total_timesteps), ("n_envs", n_envs), ("seed", seed),
                                 ("extractor", extractor)) if v is not None}
    cfg = replace(cfg, **changes) if changes else cfg
    bc = load_init_policy(init_from) if init_from is not None else None
    if bc is not None and cfg.extractor != "graph":
        raise ValueError("train_rl: init_from needs extractor='graph' (BC weights are a graph network's)")
    network: NetworkConfig | None = None
    if cfg.extractor == "graph":
        from agents.rl.models import rl_network_config

        network = bc.model.config if bc is not None else rl_network_config(cfg.network)
    train_kw = _env_kwargs(env_kwargs, assemblies, cfg, network)
    wrapper = _filter_wrapper(feasibility_filter) if feasibility_filter is not None else None
    probe = _probe_env(train_kw)
    if bc is not None:
        bc.check_robot(probe.robot, where="training env")
    eval_items = _eval_subset(eval_assemblies, cfg.eval_episodes) if eval_assemblies is not None else None
    n = cfg.n_envs or (16 if cfg.vec_env == "dummy" else max(1, len(_cpus())))
    cfg = replace(cfg, n_envs=n)
    check_rl_buffers(algo, cfg, n, probe.observation_space)  # before any env or buffer is made
    env_options = {k: getattr(probe, k) for k in ENV_OPTIONS}
    with torch_threads(cfg.num_threads), _global_rng_kept():
        from agents.rl.models import build_model

        vec = make_vec_env(train_kw, n, cfg.vec_env, wrapper)
        try:
            model = build_model(algo, vec, cfg, network, padding_value=probe.reward_failure)
            if bc is not None:
                _load_bc_weights(model, bc)
            policy = RLPolicy(model, algo, cfg, network=network, env_options=env_options, robot=probe.robot)
            tracker = _Tracker(policy, eval_items, dict(train_kw, robot=probe.robot), cfg)
            callbacks = [tracker] + ([callback] if callback is not None else [])
            model.learn(total_timesteps=cfg.total_timesteps, callback=callbacks,
                        tb_log_name=f"{algo}_{cfg.extractor}", progress_bar=False)
            tracker.finish()
        finally:
            vec.close()
    model.policy.set_training_mode(False)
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


def _cpus() -> set[int]:
    import os

    return os.sched_getaffinity(0)


def _env_kwargs(env_kwargs, assemblies, cfg: RLConfig, network: NetworkConfig | None) -> dict[str, Any]:
    kw = dict(env_kwargs or {})
    if assemblies is not None:
        if "assemblies" in kw:
            raise ValueError("train_rl: give the training assemblies once, as assemblies= (not also in env_kwargs)")
        kw["assemblies"] = assemblies
    if kw.get("pool_size") and kw.get("assemblies") is None:  # build the pool once, not once per env
        from asp_gym.episodes import build_pool

        kw["assemblies"] = build_pool(kw.pop("pool_size"), min_parts=kw.get("min_parts", 3),
                                      max_parts=kw.get("max_parts", 7), robot=kw.get("robot"),
                                      seed=kw.pop("pool_seed", 0), workers=kw.pop("pool_workers", None))
    if network is None:
        kw.setdefault("workspace_features", cfg.workspace_features)
        return kw
    from agents.rl.extractor import required_env_kwargs

    for key, need in required_env_kwargs(network.features).items():
        if need and kw.get(key) is False:
            raise ValueError(f"train_rl: env_kwargs {key}=False, but the graph network's inputs need it")
        if need:
            kw[key] = True
    return kw


def _probe_env(kw: dict[str, Any]):
    """An env with the training arguments (its robot, spaces and options; no episode is run)."""
    from asp_gym.envs.assembly_seq import AssemblySeqEnv

    return AssemblySeqEnv(**{k: v for k, v in kw.items() if k != "render_mode"})


def _filter_wrapper(scorer: Callable) -> Callable:
    if not callable(scorer):
        raise TypeError(f"feasibility_filter: expected a scorer callable (Assembly -> float), got "
                        f"{type(scorer).__name__}")
    try:
        from asp_gym.wrappers import FeasibilityFilter
    except ImportError as exc:
        raise ValueError(f"feasibility_filter: asp_gym.wrappers.FeasibilityFilter is not available ({exc})") from None
    return _FilterWrapper(FeasibilityFilter, scorer)


class _FilterWrapper:
    def __init__(self, cls, scorer) -> None:
        self.cls, self.scorer = cls, _ScoreOnly(scorer)

    def __call__(self, env):
        return self.cls(env, self.scorer)


class _ScoreOnly:
    """The scorer's score and threshold without its ``explain`` (an explanation per training episode would
    only cost time: the agent never reads it)."""

    def __init__(self, scorer) -> None:
        self.scorer = scorer
        self.threshold = getattr(scorer, "threshold", None)

    def __call__(self, assembly) -> float:
        return self.scorer(assembly)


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


class _Tracker(BaseCallback):
    """Progress bar, held-out learning curve (every ``eval_every`` env steps) and throughput."""

    def __init__(self, policy: RLPolicy, eval_items, eval_kwargs: dict[str, Any], cfg: RLConfig) -> None:
        super().__init__()
        self.policy_ = policy
        self.eval_items, self.eval_kwargs, self.cfg = eval_items, eval_kwargs, cfg
        self.curve: list[dict[str, Any]] = []
        self.next_eval = 0
        self.eval_seconds = 0.0
        self.bar = None
        self.t0 = 0.0
        self.final: EpisodeStats | None = None
        self.train_episodes = self.train_successes = 0

    def _on_training_start(self) -> None:
        self.t0 = time.perf_counter()
        if self.cfg.progress:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.cfg.total_timesteps, desc=f"train_rl {self.policy_.algo}", unit="step",
                            leave=False, dynamic_ncols=True)
        if self.eval_items:
            self._evaluate()  # the untrained policy: the curve's first point
        self.next_eval = self.cfg.eval_every

    def _on_step(self) -> bool:
        if self.bar is not None:
            self.bar.update(self.model.n_envs)
        for done, info in zip(self.locals.get("dones", ()), self.locals.get("infos", ()), strict=False):
            if done:  # a training episode ended
                self.train_episodes += 1
                self.train_successes += bool(info.get("is_success"))
        if self.eval_items and self.cfg.eval_every and self.num_timesteps >= self.next_eval:
            self._evaluate()
            while self.next_eval <= self.num_timesteps:
                self.next_eval += self.cfg.eval_every
        return True

    def _evaluate(self) -> EpisodeStats:
        te = time.perf_counter()
        self.model.policy.set_training_mode(False)
        stats = evaluate_rl(self.policy_, self.eval_items, env_kwargs=self.eval_kwargs)
        self.eval_seconds += time.perf_counter() - te
        point = {"timesteps": int(self.num_timesteps), "train_seconds": self.train_seconds,
                 "success_rate": stats.success_rate, "dead_end_rate": stats.dead_end_rate,
                 "invalid_rate": stats.invalid_rate, "by_size": stats.by_size,
                 "train_episodes": self.train_episodes, "train_successes": self.train_successes}
        if self.curve and self.curve[-1]["timesteps"] == point["timesteps"]:
            self.curve[-1] = point
        else:
            self.curve.append(point)
        if self.logger is not None:
            for key in ("success_rate", "dead_end_rate", "invalid_rate"):
                self.logger.record(f"eval/{key}", point[key])
        if self.bar is not None:
            self.bar.set_postfix(eval_success=f"{stats.success_rate:.3f}")
        self.final = stats
        return stats

    @property
    def train_seconds(self) -> float:
        return time.perf_counter() - self.t0 - self.eval_seconds

    def finish(self) -> None:
        self.seconds = self.train_seconds
        if self.eval_items and (not self.curve or self.curve[-1]["timesteps"] != self.num_timesteps):
            self._evaluate()
        if self.bar is not None:
            self.bar.close()

    def summary(self) -> dict[str, Any]:
        steps = int(self.num_timesteps)
        out: dict[str, Any] = {"timesteps": steps, "train_seconds": self.seconds,
                               "steps_per_s": steps / max(self.seconds, 1e-9), "eval_seconds": self.eval_seconds,
                               "train_episodes": self.train_episodes, "train_successes": self.train_successes,
                               "curve": self.curve}
        if self.final is not None:
            f = self.final
            out["final_eval"] = {"episodes": f.episodes, "success_rate": f.success_rate,
                                 "dead_end_rate": f.dead_end_rate, "invalid_rate": f.invalid_rate,
                                 "by_size": f.by_size}
        return out
