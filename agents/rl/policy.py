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
from asp_gym.files import atomic_path

__all__ = ["RLPolicy", "RL_FORMAT", "RL_VERSION", "ENV_OPTIONS"]

RL_FORMAT = "asp_gym.rl"
RL_VERSION = 1
ENV_OPTIONS = ("min_parts", "max_parts", "workspace_features", "geometry_features", "reward_step",
               "reward_success", "reward_failure")
"""The env arguments a trained model depends on (stored in checkpoints; episode sources are not)."""


class RLPolicy:
    """A trained SB3 model acting in ``AssemblySeq-v0``.

    :param model: the SB3 model (``MaskablePPO``, ``PPO`` or ``DQN``).
    :param algo: its name (one of :data:`~agents.rl.ALGOS`).
    :param config: the :class:`~agents.rl.RLConfig` it was trained with.
    :param network: the graph extractor's network config (None for the MLP extractor).
    :param env_options: the env's observation/reward options (:data:`ENV_OPTIONS`).
    :param robot: the robot of the training envs.
    :param train_info: training history (learning curve, timings).
    """

    def __init__(self, model, algo: str, config: RLConfig, *, network: NetworkConfig | None,
                 env_options: Mapping[str, Any], robot, train_info: dict[str, Any] | None = None) -> None:
        self.model = model
        self.algo = algo
        self.config = config
        self.network = network
        self.env_options = {k: env_options[k] for k in ENV_OPTIONS if k in env_options}
        self.robot = robot
        self.train_info = train_info or {}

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
            raise RobotMismatchError(f"this RL policy was trained for robot {self.robot.name!r}, but the {where} "
                                     f"uses {other.name!r}; train it on envs of that robot")

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the policy is Markov (greedy on the current observation)."""

    def act(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any] | None = None) -> int:
        """The most probable action (the greedy policy); MaskablePPO chooses among ``info["action_mask"]``.

        :raises ValueError: for a MaskablePPO policy when ``info`` has no ``action_mask``.
        """
        return int(self.act_batch([obs], [info or {}])[0])

    def act_batch(self, observations: Sequence[Mapping[str, np.ndarray]], infos: Sequence[Mapping[str, Any]]
                  ) -> np.ndarray:
        """Greedy actions of a batch of observations (one forward pass)."""
        obs = {k: np.stack([np.asarray(o[k]) for o in observations]) for k in observations[0]}
        masks = None
        if self.masked:
            if any("action_mask" not in i for i in infos):
                raise ValueError("RLPolicy.act: a MaskablePPO policy needs info['action_mask'] (AssemblySeq-v0 "
                                 "puts it there); MaskablePPO.predict ignores masks that are not passed")
            masks = np.stack([np.asarray(i["action_mask"]).astype(bool) for i in infos])
            actions, _ = self.model.predict(obs, deterministic=True, action_masks=masks)
        else:
            actions, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(actions).reshape(-1)

    @torch.no_grad()
    def probabilities(self, obs: Mapping[str, np.ndarray], states: Sequence[int] = (),
                      masks: np.ndarray | None = None) -> np.ndarray:
        """Per-part probabilities of the assembly of ``obs`` in other states, ``(len(states), P)``.

        For PPO / MaskablePPO the action distribution (restricted to ``masks`` when given, the valid
        actions of each state); for DQN a softmax of the Q-values (temperature 0.1, so that it ranks the
        parts as the Q-values do). Padding slots get 0.

        :param obs: one observation of the assembly (any state); its state-independent arrays are reused.
        :param states: bitmask states (default: the observation's own).
        :param masks: optional (len(states), P) valid-action masks.
        """
        from agents.graph_data import state_of_obs

        states = [int(s) for s in states] or [state_of_obs(obs)]
        n = int(np.asarray(obs["part_mask"]).sum())
        bits = np.arange(n)
        batch = {k: np.repeat(np.asarray(v)[None], len(states), axis=0) for k, v in obs.items()}
        batch["part_features"] = batch["part_features"].astype(np.float32)
        batch["part_features"][:, :n, 0] = (np.asarray(states)[:, None] >> bits) & 1
        policy = self.model.policy
        obs_t, _ = policy.obs_to_tensor(batch)
        real = np.asarray(obs["part_mask"]).astype(bool)
        if self.algo == "dqn":
            q = policy.q_net(obs_t)
            q = q.masked_fill(~torch.as_tensor(real)[None], -torch.inf)
            if masks is not None:
                q = q.masked_fill(~torch.as_tensor(np.asarray(masks).astype(bool)), -torch.inf)
            p = torch.softmax(q / 0.1, dim=-1)
            return torch.nan_to_num(p, nan=0.0).numpy()
        if self.masked:
            dist = policy.get_distribution(obs_t, action_masks=None if masks is None else np.asarray(masks))
        else:
            dist = policy.get_distribution(obs_t)
            if masks is not None:
                logits = dist.distribution.logits.masked_fill(~torch.as_tensor(np.asarray(masks).astype(bool)),
                                                              -torch.inf)
                return torch.nan_to_num(torch.softmax(logits, -1), nan=0.0).numpy()
        return dist.distribution.probs.numpy() * real

    # ------------------------------------------------------------------------------- persistence
    def save(self, path: str | os.PathLike) -> Path:
        """Write the policy to ``path`` (atomically; see the module docstring for the format)."""
        path = check_output_file(path, "RL policy file")
        payload = {
            "format": RL_FORMAT, "version": RL_VERSION, "algo": self.algo, "config": self.config.to_dict(),
            "network": self.network.to_dict() if self.network is not None else None,
            "env": dict(self.env_options), "robot": robot_to_plain(self.robot),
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

        from agents.rl.models import build_model
        from asp_gym.envs.assembly_seq import AssemblySeqEnv

        path = Path(path)
        payload = read_payload(path, RL_FORMAT, RL_VERSION, "RL policy file",
                               hints={"asp_gym.bc": " (a BC checkpoint: load it with agents.BCPolicy.load)"})
        try:
            config = RLConfig.from_dict(payload["config"])
            network = NetworkConfig.from_dict(payload["network"]) if payload["network"] is not None else None
            robot = robot_from_plain(payload["robot"])
            env_options = dict(payload["env"])
            env = AssemblySeqEnv(robot=robot, **env_options)
            model = build_model(payload["algo"], DummyVecEnv([lambda: env]), config, network,
                                padding_value=float(env_options.get("reward_failure", -1.0)), for_loading=True)
            model.policy.load_state_dict(payload["state_dict"], strict=True)
            model.policy.set_training_mode(False)
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise CheckpointError(f"{path}: incompatible {RL_FORMAT} policy file ({type(exc).__name__}: {exc})") from None
        return cls(model, payload["algo"], config, network=network, env_options=env_options, robot=robot,
                   train_info=payload.get("train_info") or {})

    def __repr__(self) -> str:
        net = "mlp" if self.network is None else f"graph ({self.network.variant})"
        return f"RLPolicy({self.algo}, {net}, robot={self.robot.name!r})"
