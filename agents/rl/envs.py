"""The training envs of the RL baselines: SB3 vector envs of ``AssemblySeq-v0`` or, on the 3D level,
``AssemblySeq3D-v0`` (:func:`make_vec_env`), the env arguments the encoder needs, and the optional feasibility
filter of the training episodes."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from agents.model_config import NetworkConfig
from agents.rl.config import RLConfig
from agents.rl.inputs3d import ENV_IDS, GraphInputs3D, env_class

__all__ = ["ENV_ID", "make_vec_env", "training_env_kwargs", "probe_env", "filter_wrapper"]

ENV_ID = ENV_IDS["flat"]


def make_vec_env(env_kwargs: dict[str, Any], n_envs: int, vec_env: str = "dummy",
                 wrapper: Callable | None = None, level: str = "flat", graph_inputs: bool = False):
    """An SB3 vector env of ``n_envs`` envs of ``level`` (``AssemblySeq-v0`` or ``AssemblySeq3D-v0``; each in
    a ``Monitor``).

    :param env_kwargs: the envs' arguments (``gym.make`` adds the registered ``TimeLimit``).
    :param vec_env: ``"dummy"`` (in this process: :class:`~agents.rl.vec_env.LeanDummyVecEnv`) or ``"subproc"``
        (``SubprocVecEnv``, ``spawn``); one env always runs in this process.
    :param wrapper: optional ``wrapper(env) -> env`` applied inside each env (e.g. a FeasibilityFilter).
    :param level: ``"flat"`` or ``"frames3d"``.
    :param graph_inputs: 3D level: add the graph extractor's inputs (:class:`agents.rl.inputs3d.GraphInputs3D`).
    """
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from agents.rl.vec_env import LeanDummyVecEnv

    fns = [_EnvFactory(env_kwargs, wrapper, level, graph_inputs) for _ in range(n_envs)]
    if vec_env == "subproc" and n_envs > 1:
        return SubprocVecEnv(fns, start_method="spawn")
    return LeanDummyVecEnv(fns)


class _EnvFactory:
    """A picklable env constructor (SubprocVecEnv sends it to its workers)."""

    def __init__(self, env_kwargs: dict[str, Any], wrapper: Callable | None, level: str = "flat",
                 graph_inputs: bool = False) -> None:
        self.env_kwargs, self.wrapper = env_kwargs, wrapper
        self.level, self.graph_inputs = level, graph_inputs

    def __call__(self):
        from stable_baselines3.common.monitor import Monitor

        import asp_gym  # noqa: F401  (registers the env in a fresh worker process)

        env = gym.make(ENV_IDS[self.level], **self.env_kwargs)
        if self.wrapper is not None:
            env = self.wrapper(env)
        if self.graph_inputs:  # inside _LeanInfo: it reads info["assembly"]
            env = GraphInputs3D(env)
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


def training_env_kwargs(env_kwargs, assemblies, cfg: RLConfig, network: NetworkConfig | None,
                        level: str = "flat") -> dict[str, Any]:
    """The training envs' arguments: ``env_kwargs``, the assemblies (a pool built once when ``pool_size`` is
    given) and the observation options the encoder needs (none on the 3D level: the graph extractor's extra
    inputs come from :class:`~agents.rl.inputs3d.GraphInputs3D`)."""
    kw = dict(env_kwargs or {})
    if assemblies is not None:
        if "assemblies" in kw:
            raise ValueError("train_rl: give the training assemblies once, as assemblies= (not also in env_kwargs)")
        kw["assemblies"] = assemblies
    if kw.get("pool_size") and kw.get("assemblies") is None:  # build the pool once, not once per env
        from asp_gym.episodes import build_pool

        extra = {} if level == "flat" else {"level": level, "hold_budget": kw.get("hold_budget", 1)}
        kw["assemblies"] = build_pool(kw.pop("pool_size"), min_parts=kw.get("min_parts", 3),
                                      max_parts=kw.get("max_parts", 7), robot=kw.get("robot"),
                                      seed=kw.pop("pool_seed", 0), workers=kw.pop("pool_workers", None), **extra)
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


def probe_env(kw: dict[str, Any], level: str = "flat"):
    """An env of ``level`` with the training arguments (its robot, spaces and options; no episode is run)."""
    return env_class(level)(**{k: v for k, v in kw.items() if k != "render_mode"})


def filter_wrapper(scorer: Callable) -> Callable:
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
