"""A trained RL baseline as a policy (``act(obs, info)``), with per-part probabilities and safe checkpoints.

Checkpoint file (a ``torch.save`` dict read back with ``weights_only=True``, so loading runs no pickled
code, unlike SB3's own zip files, whose ``data`` holds cloudpickled objects)::

    {"format": "asp_gym.rl", "version": 1,
     "algo": "maskable_ppo" | "ppo" | "dqn",
     "config": RLConfig.to_dict(),
     "network": NetworkConfig.to_dict() or None,     # the graph extractor's network
     "env": {...},                                   # the observation options the model was trained on
     "robot": robot_to_plain(robot),
     "state_dict": {...},                            # the SB3 policy's tensors
     "train_info": {...}, "versions": {...}}

Loading rebuilds the SB3 model from these (a DQN gets a one-transition replay buffer: a loaded model
acts; train a new one to learn more).

Since issue 21 a checkpoint also holds ``"level"``: ``"flat"`` (``AssemblySeq-v0``; files without the key) or
``"frames3d"`` (``AssemblySeq3D-v0``; ``"env"`` then holds ``hold_budget`` too).

A policy acts on any env of its level and robot, not only on one made with its training options
(:meth:`RLPolicy.observation`, :class:`agents.rl.inputs.ModelInputs`): the inputs the training env added are
computed from ``info["assembly"]`` and the policy's robot exactly as the env computes them, other padding sizes
(``max_parts``) are padded or cut, and inputs the model does not read are dropped; an env of the other level is
refused in one line.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from agents.checkpoint import (
    CheckpointError,
    check_output_file,
    library_versions,
    read_payload,
    robot_from_plain,
    robot_to_plain,
    same_robot,
)
from agents.metrics import as_jsonable
from agents.model import NetworkConfig
from agents.rl.config import RLConfig
from agents.rl.inputs import COMPUTED_INPUTS, ModelInputs, fit_array
from agents.rl.inputs3d import ENV_IDS
from asp_gym.files import atomic_path

__all__ = ["RLPolicy", "RL_FORMAT", "RL_VERSION", "ENV_OPTIONS", "ENV_OPTIONS_3D", "COMPUTED_INPUTS", "env_options_of"]

RL_FORMAT = "asp_gym.rl"
RL_VERSION = 1
ENV_OPTIONS = ("min_parts", "max_parts", "workspace_features", "geometry_features", "reward_step",
               "reward_success", "reward_failure")
"""The env arguments a trained model depends on (stored in checkpoints; episode sources are not)."""
ENV_OPTIONS_3D = (*ENV_OPTIONS, "hold_budget")
"""The same on the 3D level (``AssemblySeq3D-v0``), with its holding budget."""


def env_options_of(level: str) -> tuple[str, ...]:
    """:data:`ENV_OPTIONS` or, on ``"frames3d"``, :data:`ENV_OPTIONS_3D`."""
    return ENV_OPTIONS_3D if level == "frames3d" else ENV_OPTIONS


class RLPolicy:
    """A trained SB3 model acting in ``AssemblySeq-v0`` (or, trained on the 3D level, ``AssemblySeq3D-v0``).

    :param model: the SB3 model (``MaskablePPO``, ``PPO`` or ``DQN``).
    :param algo: its name (one of :data:`~agents.rl.ALGOS`).
    :param config: the :class:`~agents.rl.RLConfig` it was trained with.
    :param network: the graph extractor's network config (None for the MLP extractor).
    :param env_options: the env's observation/reward options (:data:`ENV_OPTIONS`).
    :param robot: the robot of the training envs.
    :param train_info: training history (learning curve, timings).
    :param level: the level of the training envs (``"flat"`` or ``"frames3d"``).
    """

    def __init__(self, model, algo: str, config: RLConfig, *, network: NetworkConfig | None,
                 env_options: Mapping[str, Any], robot, train_info: dict[str, Any] | None = None,
                 level: str = "flat") -> None:
        if level not in ENV_IDS:
            raise ValueError(f"RLPolicy: level={level!r} is not one of {tuple(ENV_IDS)}")
        self.model = model
        self.algo = algo
        self.config = config
        self.network = network
        self.level = level
        self.env_options = {k: env_options[k] for k in env_options_of(level) if k in env_options}
        self.robot = robot
        self.train_info = train_info or {}
        self._inputs = ModelInputs(model.observation_space, level)

    @property
    def env_id(self) -> str:
        """The registered env of the policy's level (``"AssemblySeq-v0"`` or ``"AssemblySeq3D-v0"``)."""
        return ENV_IDS[self.level]

    @property
    def masked(self) -> bool:
        """Whether the policy acts only among the valid actions (MaskablePPO)."""
        return self.algo == "maskable_ppo"

    # ------------------------------------------------------------------------------- acting
    def check_robot(self, robot, where: str = "env") -> None:
        """Raise :class:`~agents.RobotMismatchError` unless ``robot`` is the robot it was trained for."""
        from agents.bc_policy import RobotMismatchError
        from asp_gym.sim.robot import get_robot

        other = get_robot(robot)
        if not same_robot(other, self.robot):
            raise RobotMismatchError(
                f"this RL policy was trained for robot {self.robot.name!r} (base at {tuple(self.robot.base_pos_m)} m, "
                f"yaw {self.robot.base_yaw_deg} deg), but the {where} uses {other.name!r} (base at "
                f"{tuple(other.base_pos_m)} m, yaw {other.base_yaw_deg} deg); train it on envs of that robot "
                f"(train_rl env_kwargs robot=, or asp-gym rl train on a dataset generated with --robot {other.name})")

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the policy is Markov (greedy on the current observation)."""

    def observation(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any] | None = None
                    ) -> dict[str, np.ndarray]:
        """``obs`` (of any ``AssemblySeq-v0`` env of the policy's robot) as the model was trained to read it.

        Inputs the training env added and ``obs`` lacks (:data:`COMPUTED_INPUTS`) are computed from
        ``info["assembly"]`` with the policy's robot, as the env computes them (the face geometry, without
        an assembly, from ``obs["part_workspace"]``); arrays are padded or cut to the model's ``max_parts``
        slots; inputs the model does not read are dropped. An ``obs`` of an env made with the training
        options is returned as it is.

        :param obs: the env's observation.
        :param info: the env's info (``AssemblySeq-v0`` gives ``assembly`` and ``robot``).
        :raises agents.RobotMismatchError: when ``info["robot"]`` names another robot.
        :raises ValueError: when an input is missing and cannot be computed (no ``info["assembly"]``), when
            ``info["assembly"]`` is not the observation's assembly, or when the assembly has more parts than
            the model's ``max_parts``.
        """
        info = info or {}
        if "robot" in info and info["robot"] != self.robot.name:  # the env reports its robot by name
            self.check_robot(info["robot"])
        return self._inputs(obs, info, self.robot)

    def act(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any] | None = None) -> int:
        """The most probable action (the greedy policy); MaskablePPO chooses among ``info["action_mask"]``.

        Acts on any ``AssemblySeq-v0`` env of its robot (see :meth:`observation`).

        :raises ValueError: for a MaskablePPO policy when ``info`` has no ``action_mask``, and as
            :meth:`observation`.
        :raises agents.RobotMismatchError: when ``info["robot"]`` names another robot.
        """
        return int(self.act_batch([obs], [info or {}])[0])

    def act_batch(self, observations: Sequence[Mapping[str, np.ndarray]], infos: Sequence[Mapping[str, Any]]
                  ) -> np.ndarray:
        """Greedy actions of a batch of observations (one forward pass); each action is a slot of its own
        observation (below its env's ``max_parts``)."""
        if len(observations) != len(infos):
            raise ValueError(f"RLPolicy.act_batch: {len(observations)} observations but {len(infos)} infos")
        slots = [len(o["part_mask"]) for o in observations]
        converted = [self.observation(o, i) for o, i in zip(observations, infos, strict=True)]
        obs = {k: np.stack([o[k] for o in converted]) for k in converted[0]}
        p = self._inputs.num_parts
        if self.masked:
            if any("action_mask" not in i for i in infos):
                raise ValueError("RLPolicy.act: a MaskablePPO policy needs info['action_mask'] (AssemblySeq-v0 "
                                 "puts it there); MaskablePPO.predict ignores masks that are not passed")
            masks = np.stack([fit_array(np.asarray(i["action_mask"]).astype(bool), (p,)) for i in infos])
            actions, _ = self.model.predict(obs, deterministic=True, action_masks=masks)
        elif min(slots) < p:  # the env has fewer slots than the model: the greedy choice among those it has
            masks = np.arange(p)[None, :] < np.asarray(slots)[:, None]
            actions = self._greedy(obs, masks)
        else:
            actions, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(actions).reshape(-1)

    @torch.no_grad()
    def _greedy(self, obs: dict[str, np.ndarray], masks: np.ndarray) -> np.ndarray:
        """PPO / DQN greedy actions among ``masks`` (what ``predict(deterministic=True)`` gives when the
        best action lies in the masks)."""
        policy = self.model.policy
        obs_t, _ = policy.obs_to_tensor(obs)
        scores = policy.q_net(obs_t) if self.algo == "dqn" else policy.get_distribution(obs_t).distribution.logits
        return scores.masked_fill(~torch.as_tensor(masks), -torch.inf).argmax(dim=1).numpy()

    @torch.no_grad()
    def probabilities(self, obs: Mapping[str, np.ndarray], states: Sequence[int] = (),
                      masks: np.ndarray | None = None, info: Mapping[str, Any] | None = None) -> np.ndarray:
        """Per-part probabilities of the assembly of ``obs`` in other states, ``(len(states), P)`` with ``P``
        the slots of ``obs`` (its env's ``max_parts``).

        For PPO / MaskablePPO the action distribution (restricted to ``masks`` when given, the valid
        actions of each state); for DQN a softmax of the Q-values (temperature 0.1, so that it ranks the
        parts as the Q-values do). Padding slots get 0.

        :param obs: one observation of the assembly (any state); its state-independent arrays are reused.
        :param states: bitmask states (default: the observation's own).
        :param masks: optional (len(states), P) valid-action masks.
        :param info: the env's info of ``obs``: its ``assembly`` gives the inputs an env made without the
            training options does not (see :meth:`observation`).
        """
        from agents.graph_data import state_of_obs

        slots = len(obs["part_mask"])
        states = [int(s) for s in states] or [state_of_obs(obs)]
        obs = self.observation(obs, info)
        p = self._inputs.num_parts
        n = int(np.asarray(obs["part_mask"]).sum())
        bits = np.arange(n)
        batch = {k: np.repeat(np.asarray(v)[None], len(states), axis=0) for k, v in obs.items()}
        batch["part_features"] = batch["part_features"].astype(np.float32)
        batch["part_features"][:, :n, 0] = (np.asarray(states)[:, None] >> bits) & 1
        if self.level == "frames3d" and states != [state_of_obs(obs)]:
            batch["part_status"][:, :n] = _status_3d(states, n, info)
        if masks is not None:
            masks = np.asarray(masks).astype(bool)
            if masks.shape != (len(states), slots):
                raise ValueError(f"RLPolicy.probabilities: masks of shape {masks.shape}, expected "
                                 f"{(len(states), slots)} (one row per state, one column per slot of obs)")
            masks = fit_array(masks, (len(states), p))
        policy = self.model.policy
        obs_t, _ = policy.obs_to_tensor(batch)
        real = np.asarray(obs["part_mask"]).astype(bool)
        if self.algo == "dqn":
            q = policy.q_net(obs_t)
            q = q.masked_fill(~torch.as_tensor(real)[None], -torch.inf)
            if masks is not None:
                q = q.masked_fill(~torch.as_tensor(masks), -torch.inf)
            out = torch.nan_to_num(torch.softmax(q / 0.1, dim=-1), nan=0.0).numpy()
        elif self.masked:
            dist = policy.get_distribution(obs_t, action_masks=masks)
            out = dist.distribution.probs.numpy() * real
        else:
            dist = policy.get_distribution(obs_t)
            if masks is not None:
                logits = dist.distribution.logits.masked_fill(~torch.as_tensor(masks), -torch.inf)
                out = torch.nan_to_num(torch.softmax(logits, -1), nan=0.0).numpy()
            else:
                out = dist.distribution.probs.numpy() * real
        return fit_array(out, (len(states), slots))

    # ------------------------------------------------------------------------------- persistence
    def save(self, path: str | os.PathLike) -> Path:
        """Write the policy to ``path`` (atomically; see the module docstring for the format)."""
        path = check_output_file(path, "RL policy file")
        payload = {
            "format": RL_FORMAT, "version": RL_VERSION, "algo": self.algo, "config": self.config.to_dict(),
            "network": self.network.to_dict() if self.network is not None else None,
            "env": dict(self.env_options), "robot": robot_to_plain(self.robot), "level": self.level,
            "state_dict": {k: v.detach().clone() for k, v in self.model.policy.state_dict().items()},
            "train_info": as_jsonable(self.train_info), "versions": library_versions(),
        }
        with atomic_path(path) as tmp:  # a temporary file next to it, replacing it only when complete
            torch.save(payload, tmp)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> RLPolicy:
        """Read a policy written by :meth:`save` (safely, ``weights_only=True``).

        :raises agents.checkpoint.CheckpointNotFoundError: (a FileNotFoundError) when ``path`` does not exist.
        :raises agents.checkpoint.CheckpointError: (a ValueError) when the file is not a readable
            ``asp_gym.rl`` policy of this version, or its weights do not fit its configuration (the message
            names the file).
        """
        from stable_baselines3.common.vec_env import DummyVecEnv

        from agents.rl.inputs3d import GraphInputs3D, env_class
        from agents.rl.models import build_model

        path = Path(path)
        payload = read_payload(path, RL_FORMAT, RL_VERSION, "RL policy",
                               hints={"asp_gym.bc": " (a BC checkpoint: load it with agents.BCPolicy.load)"})
        try:
            config = RLConfig.from_dict(payload["config"])
            network = NetworkConfig.from_dict(payload["network"]) if payload["network"] is not None else None
            robot = robot_from_plain(payload["robot"])
            env_options = dict(payload["env"])
            level = payload.get("level", "flat")  # files written before issue 21 are flat
            if level not in ENV_IDS:
                raise ValueError(f"unknown level {level!r}")
            env = env_class(level)(robot=robot, **env_options)
            if level == "frames3d" and network is not None:
                env = GraphInputs3D(env)  # the graph extractor's observation space
            model = build_model(payload["algo"], DummyVecEnv([lambda: env]), config, network,
                                padding_value=float(env_options.get("reward_failure", -1.0)), for_loading=True)
            model.policy.load_state_dict(payload["state_dict"], strict=True)
            model.policy.set_training_mode(False)
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise CheckpointError(f"{path}: incompatible {RL_FORMAT} policy file ({type(exc).__name__}: {exc})") from None
        return cls(model, payload["algo"], config, network=network, env_options=env_options, robot=robot,
                   train_info=payload.get("train_info") or {}, level=level)

    def __repr__(self) -> str:
        net = "mlp" if self.network is None else f"graph ({self.network.variant})"
        level = "" if self.level == "flat" else f", level={self.level!r}"
        return f"RLPolicy({self.algo}, {net}, robot={self.robot.name!r}{level})"


def _status_3d(states: list[int], n: int, info: Mapping[str, Any] | None) -> np.ndarray:
    """(len(states), n, 2) int8 ``[stable, held]`` of the parts of a 3D assembly in ``states`` (the stability facts
    of ``info["assembly"]``: a record's table carries them)."""
    item = (info or {}).get("assembly")
    if item is None:
        raise ValueError("RLPolicy.probabilities: a 3D-level policy needs info (with info['assembly']) to score other "
                         "states than the observation's (their stable / held flags come from the assembly)")
    table = getattr(item, "table", None)
    if table is not None and getattr(table, "stability", None) is not None:
        facts = table.stability
    else:
        from asp_gym.stability import stability_facts

        facts = stability_facts(getattr(item, "assembly", item))
    bits = np.arange(n)
    st = np.asarray(states, dtype=np.int64)[:, None]
    held = np.asarray([facts.held_parts(int(s)) if s else 0 for s in states], dtype=np.int64)[:, None]
    return np.stack([((st & ~held) >> bits) & 1, (held >> bits) & 1], axis=-1).astype(np.int8)
