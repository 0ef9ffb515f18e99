"""The Graph Assembly Network as a stable-baselines3 features extractor, and policies whose action logits
(or Q-values) belong to parts.

SB3 has no graph observation space, so the extractor reads the env's padded ``Dict`` observation (which
SB3 casts to float32, index arrays included) and rebuilds (:mod:`agents.rl.obs_batch`), for the whole batch, the
:class:`~agents.graph_data.DenseBatch` that behaviour cloning trains on: the same node inputs
(:class:`~agents.features.FeatureConfig`), so a BC checkpoint's weights fit the extractor unchanged.

* :class:`GraphFeaturesExtractor` runs the network trunk (:meth:`GraphAssemblyNetwork.embed_dense
  <agents.model.GraphAssemblyNetwork.embed_dense>`) and outputs, per observation, the part embeddings
  padded to ``max_parts`` and flattened, followed by the part mask: ``(B, P * (C + 1))``.
* :class:`PartActorCritic` (the "mlp extractor" of an actor-critic policy) turns them into one logit per
  part, ``w . h_i + b`` (the BC head's form, so it can start from the BC head), with padding slots at
  -1e8, and a value from the mean- and max-pooled part embeddings.
* :class:`GraphActorCriticPolicy` (PPO) and :class:`MaskableGraphActorCriticPolicy` (MaskablePPO) use
  those logits directly as the action distribution's logits; :class:`GraphDQNPolicy` has one Q-value per
  part from a small MLP of its embedding, padding slots fixed at the return of an invalid action.

On the 3D level (a network of ``FeatureConfig(level="frames3d")``) the part inputs are built from
``part_pose``, ``part_on_table`` and the state's ``part_status``, the edge inputs gain the one-hot axis of
``surface_relation_axis``: the inputs of :mod:`agents.graph_data3d`, bit for bit.

Shapes: ``B`` observations, ``P = max_parts`` part slots, ``M = 4 P`` surface slots (3D level: ``6 P``), ``C`` the
network width. Batches may mix assemblies of any size; the dense batch is cut to the largest one in the batch.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import torch
from sb3_contrib.common.maskable.policies import MaskableMultiInputActorCriticPolicy
from stable_baselines3.common.policies import MultiInputActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.dqn.policies import MultiInputPolicy as DQNMultiInputPolicy
from stable_baselines3.dqn.policies import QNetwork
from torch import Tensor, nn

from agents.features import FeatureConfig, sinusoidal_encoding
from agents.graph_data import DenseBatch
from agents.model import GraphAssemblyNetwork, NetworkConfig, network_config
from agents.rl.obs_batch import (
    assembly_groups,
    dense_batch_and_keys,
    dense_batch_from_obs,
    graphs_of,
    part_inputs,
    surface_slots,
)
from agents.rl.shared_cache import SharedSurfaceCache

__all__ = ["GraphFeaturesExtractor", "dense_batch_from_obs", "embed_by_size", "PartActorCritic", "PartQHead",
           "GraphActorCriticPolicy", "MaskableGraphActorCriticPolicy", "GraphDQNPolicy", "PADDING_LOGIT",
           "BY_SIZE_MIN", "required_env_kwargs", "graph_input_keys", "as_network_config"]

BY_SIZE_MIN = 1025
"""Batches of at least this many states run the network once per assembly size (:func:`embed_by_size`). Measured
on one core: when it was introduced (192), a 256-state PPO minibatch of the 3-7 mix ran 1.5x faster that way;
with this code one pass is faster at the default 512 states (forward and backward 75-101 ms against 87-140 ms,
8 alternated measurements, load ~6: the state-independent blocks already run per surface count inside one
pass), so only batches beyond 1,024 states split."""
PADDING_LOGIT = -1e8
"""Logit of a padding slot (not a part): never sampled (the value sb3-contrib uses for masked actions)."""


def as_network_config(network: NetworkConfig | dict | str) -> NetworkConfig:
    """A :class:`NetworkConfig` from a config, its ``to_dict()`` form or a variant name."""
    if isinstance(network, NetworkConfig):
        return network
    if isinstance(network, str):
        return network_config(network)
    if isinstance(network, dict):
        return NetworkConfig.from_dict(network)
    raise TypeError(f"network: expected a NetworkConfig, its dict or a variant name, got {type(network).__name__}")


def required_env_kwargs(features: FeatureConfig) -> dict[str, bool]:
    """The ``AssemblySeq-v0`` observation options a graph extractor with these node inputs needs (none on the 3D
    level, whose extra inputs come from :class:`agents.rl.inputs3d.GraphInputs3D`)."""
    if features.frames3d:
        return {}
    return {"workspace_features": bool(features.workspace), "geometry_features": bool(features.workspace
                                                                                      or features.contact)}


def graph_input_keys(features: FeatureConfig) -> set[str]:
    """The observation keys a graph extractor with these node inputs reads."""
    need = {"part_features", "part_mask", "surface_features", "surface_mask", "surface_part", "surface_relation"}
    if features.frames3d:
        need |= {"surface_relation_axis", "part_status", "part_on_table"}
    if features.workspace:
        need |= {"part_pose" if features.frames3d else "part_workspace", "surface_workspace"}
    if features.contact:
        need.add("surface_contact")
    return need


class GraphFeaturesExtractor(BaseFeaturesExtractor):
    """The Graph Assembly Network trunk on ``AssemblySeq-v0`` observations, or on ``AssemblySeq3D-v0`` ones with
    :class:`~agents.rl.inputs3d.GraphInputs3D`'s inputs for a network of ``FeatureConfig(level="frames3d")`` (an SB3
    features extractor).

    :param observation_space: the env's ``Dict`` observation space; it must hold the inputs the network
        config needs (``workspace_features=True`` and ``geometry_features=True`` for the geometric
        inputs; :func:`required_env_kwargs` says which).
    :param network: a :class:`NetworkConfig`, its ``to_dict()`` form or a variant name (default
        ``"relational"``, the measured best BC network).

    Output: ``(B, P * (C + 1))``: the part embeddings ``(B, P, C)`` (zeros on padding) flattened, then the
    part mask ``(B, P)``; :meth:`split` undoes it.
    """

    def __init__(self, observation_space: gym.spaces.Dict, network: NetworkConfig | dict | str = "relational"):
        cfg = as_network_config(network)
        if cfg.features.stochastic:
            raise ValueError("GraphFeaturesExtractor: random encodings or id permutations (ablations) are not "
                             "supported; use a network with FeatureConfig(pe_mode='sinusoidal') and no permutations")
        keys = set(observation_space.spaces)
        level = "frames3d" if "surface_relation_axis" in keys else "flat"
        if level != cfg.features.level:
            raise ValueError(f"GraphFeaturesExtractor: the network reads {cfg.features.level!r} graphs, the observation "
                             f"is of the {level!r} level; use a network with FeatureConfig(level={level!r})")
        missing = sorted(graph_input_keys(cfg.features) - keys)
        if missing:
            hint = ("wrap the env in agents.rl.inputs3d.GraphInputs3D" if cfg.features.frames3d
                    else f"make the env with {required_env_kwargs(cfg.features)}")
            raise ValueError(f"GraphFeaturesExtractor: the observation lacks {missing}, which this network's inputs "
                             f"need; {hint}")
        num_parts = int(observation_space["part_mask"].shape[0])
        num_surfaces = int(observation_space["surface_mask"].shape[0])
        channels = cfg.hidden_channels
        super().__init__(observation_space, features_dim=num_parts * (channels + 1))
        self.config = cfg
        self.num_parts, self.channels = num_parts, channels
        self.network = GraphAssemblyNetwork(cfg)
        ids = max(num_parts, num_surfaces)
        pe = sinusoidal_encoding(range(ids), cfg.features.pe_dim) if cfg.features.id_dim else torch.zeros(ids, 0)
        self.register_buffer("pe", pe, persistent=False)
        self.cache = SharedSurfaceCache()

    def forward(self, observations: dict[str, Tensor]) -> Tensor:
        if self.training or torch.is_grad_enabled():
            hp = self.embed(dense_batch_from_obs(observations, self.config.features, self.pe))  # (B, n, C)
        else:  # fixed weights: the state-independent layers come from the cache where they can
            with torch.inference_mode():
                hp = self._embed_cached(observations)
        b, n, c = hp.shape
        if n < self.num_parts:
            hp = torch.cat([hp, hp.new_zeros(b, self.num_parts - n, c)], dim=1)
        mask = (observations["part_mask"] > 0.5).to(hp.dtype)
        return torch.cat([hp.reshape(b, -1), mask], dim=1)

    def _embed_cached(self, obs: dict[str, Tensor]) -> Tensor:
        """Part embeddings (B, n, C) with the state-independent layers from :attr:`cache`; the surface inputs are
        converted only for the assemblies it misses (a network without state-aware surface blocks reads nothing
        else of them: its embeddings, pair features and surface slots)."""
        f = self.config.features
        x_part, pmask, m = part_inputs(obs, f, self.pe)
        n = pmask.shape[1]
        if self.network.first_state_block < len(self.network.surface_convs):  # state-aware surface blocks
            batch, first, keys = dense_batch_and_keys(obs, f, self.pe)
            shared, pairs = self.cache.lookup(self.network, keys, pmask[first].sum(1),
                                              lambda idx: _graphs(batch, idx), n, m)
            return self.network.embed_dense(batch, shared, pairs)
        first, inverse, keys = assembly_groups(obs)
        shared, pairs = self.cache.lookup(self.network, keys, pmask[first].sum(1),
                                          lambda idx: graphs_of(obs, f, self.pe, first[idx], n, m), n, m)
        smask, surface_part = surface_slots(obs, first, n, m)
        batch = DenseBatch(x_surface=shared, relation=shared.new_zeros(shared.shape[0], 0, 0, 0), surface_mask=smask,
                           surface_part=surface_part, graph_index=inverse, x_part=x_part, part_mask=pmask)
        return self.network.embed_dense(batch, shared, pairs)  # (reads neither x_surface nor relation)

    def embed(self, batch: DenseBatch) -> Tensor:
        """Part embeddings (B, n, C) of ``batch``: for batches of :data:`BY_SIZE_MIN` states or more, the
        network run once per assembly size in the batch (:func:`embed_by_size`)."""
        if batch.num_states >= BY_SIZE_MIN:
            return embed_by_size(self.network, batch)
        return self.network.embed_dense(batch)

    def split(self, features: Tensor) -> tuple[Tensor, Tensor]:
        """``(embeddings (B, P, C), part mask (B, P) bool)`` of this extractor's output."""
        return split_features(features, self.num_parts, self.channels)


def _graphs(batch: DenseBatch, idx: Tensor) -> DenseBatch:
    """The graphs ``idx`` of ``batch``, without its states."""
    return DenseBatch(x_surface=batch.x_surface[idx], relation=batch.relation[idx], surface_mask=batch.surface_mask[idx],
                      surface_part=batch.surface_part[idx], graph_index=torch.zeros(0, dtype=torch.long),
                      x_part=batch.x_part[:0], part_mask=batch.part_mask[:0])


def embed_by_size(network: GraphAssemblyNetwork, batch: DenseBatch) -> Tensor:
    """``network.embed_dense(batch)``, computed once per part count: each size runs on tensors cut to its
    own surface and part counts (the surface layers cost O(M^2) per assembly, the relational ones O(N^2)
    per state, so a 3-part assembly padded to a 7-part batch's width costs several times its own work).

    Equal to one ``embed_dense`` call up to float rounding: every layer acts within one assembly.
    """
    parts = batch.part_mask.sum(1)
    sizes = torch.unique(parts)
    if sizes.numel() <= 1:
        return network.embed_dense(batch)
    n_all, pieces, order = batch.x_part.shape[1], [], []
    sm_count = batch.surface_mask.sum(1)
    for size in sizes.tolist():
        states = torch.nonzero(parts == size).squeeze(1)
        groups, gi = torch.unique(batch.graph_index[states], return_inverse=True)
        n, m = max(int(size), 1), max(int(sm_count[groups].max()), 1)
        sub = DenseBatch(x_surface=batch.x_surface[groups, :m], relation=batch.relation[groups, :m, :m],
                         surface_mask=batch.surface_mask[groups, :m],
                         surface_part=batch.surface_part[groups, :m].clamp(max=n - 1),
                         graph_index=gi, x_part=batch.x_part[states, :n], part_mask=batch.part_mask[states, :n])
        hp = network.embed_dense(sub)
        pieces.append(torch.cat([hp, hp.new_zeros(hp.shape[0], n_all - n, hp.shape[2])], dim=1)
                      if n < n_all else hp)
        order.append(states)
    inverse = torch.empty_like(parts, dtype=torch.long)
    perm = torch.cat(order)
    inverse[perm] = torch.arange(perm.numel())
    return torch.cat(pieces, dim=0)[inverse]


def split_features(features: Tensor, num_parts: int, channels: int) -> tuple[Tensor, Tensor]:
    b = features.shape[0]
    hp = features[:, : num_parts * channels].reshape(b, num_parts, channels)
    return hp, features[:, num_parts * channels:] > 0.5


def _pool(hp: Tensor, mask: Tensor) -> Tensor:
    """(B, 2C): mean and max of the real parts' embeddings."""
    m = mask.unsqueeze(-1).to(hp.dtype)
    mean = (hp * m).sum(1) / m.sum(1).clamp(min=1.0)
    mx = hp.masked_fill(~mask.unsqueeze(-1), -1e4).amax(1)
    return torch.cat([mean, torch.where(mask.any(1, keepdim=True), mx, torch.zeros_like(mx))], dim=1)


class PartActorCritic(nn.Module):
    """Per-part action logits and a pooled value latent from :class:`GraphFeaturesExtractor` features.

    ``logit_i = w . h_i + b`` for real parts (padding: :data:`PADDING_LOGIT`); value latent
    ``tanh(W [mean_i h_i, max_i h_i] + c)``. Plays the role of SB3's ``mlp_extractor``: ``latent_dim_pi``
    is the number of part slots (the policy's action net is the identity), ``latent_dim_vf`` the value
    latent's size.

    :param num_parts: part slots P (the action space size).
    :param channels: embedding width C.
    :param value_hidden: value latent size.
    """

    def __init__(self, num_parts: int, channels: int, value_hidden: int = 64) -> None:
        super().__init__()
        self.num_parts, self.channels = num_parts, channels
        self.latent_dim_pi = num_parts
        self.latent_dim_vf = value_hidden
        self.actor = nn.Linear(channels, 1)
        self.critic = nn.Sequential(nn.Linear(2 * channels, value_hidden), nn.Tanh())

    def forward_actor(self, features: Tensor) -> Tensor:
        hp, mask = split_features(features, self.num_parts, self.channels)
        logits = self.actor(hp).squeeze(-1)
        return logits.masked_fill(~mask, PADDING_LOGIT)

    def forward_critic(self, features: Tensor) -> Tensor:
        hp, mask = split_features(features, self.num_parts, self.channels)
        return self.critic(_pool(hp, mask))

    def forward(self, features: Tensor) -> tuple[Tensor, Tensor]:
        return self.forward_actor(features), self.forward_critic(features)


class _PartLogitsMixin:
    """Actor-critic policies whose action logits are :class:`PartActorCritic`'s per-part logits."""

    def _build_mlp_extractor(self) -> None:
        fe = self.features_extractor
        if not isinstance(fe, GraphFeaturesExtractor):
            raise TypeError(f"{type(self).__name__} needs features_extractor_class=GraphFeaturesExtractor")
        if fe.num_parts != self.action_space.n:
            raise ValueError(f"{type(self).__name__}: {fe.num_parts} part slots but {self.action_space.n} actions")
        self.mlp_extractor = PartActorCritic(fe.num_parts, fe.channels, **getattr(self, "_head_kwargs", {}))

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        self.action_net = nn.Identity()  # the logits come per part from the embeddings
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)


class GraphActorCriticPolicy(_PartLogitsMixin, MultiInputActorCriticPolicy):
    """PPO's ``MultiInputPolicy`` with the graph extractor and per-part logits (no orthogonal init: the
    network has its own)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", GraphFeaturesExtractor)
        kwargs.setdefault("ortho_init", False)
        super().__init__(*args, **kwargs)


class MaskableGraphActorCriticPolicy(_PartLogitsMixin, MaskableMultiInputActorCriticPolicy):
    """MaskablePPO's ``MultiInputPolicy`` with the graph extractor and per-part logits (the env's action
    mask is applied on top of them)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", GraphFeaturesExtractor)
        kwargs.setdefault("ortho_init", False)
        super().__init__(*args, **kwargs)


class PartQHead(nn.Module):
    """One Q-value per part: ``q_i = MLP(h_i)`` for real parts; padding slots hold ``padding_value``
    (the return of an invalid action: the episode ends with the failure reward).

    :param num_parts: part slots P.
    :param channels: embedding width C.
    :param hidden: hidden layer size of the MLP.
    :param padding_value: Q-value of a padding slot.
    """

    def __init__(self, num_parts: int, channels: int, hidden: int = 64, padding_value: float = -1.0) -> None:
        super().__init__()
        self.num_parts, self.channels = num_parts, channels
        self.padding_value = float(padding_value)
        self.mlp = nn.Sequential(nn.Linear(channels, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, features: Tensor) -> Tensor:
        hp, mask = split_features(features, self.num_parts, self.channels)
        q = self.mlp(hp).squeeze(-1)
        return torch.where(mask, q, torch.full_like(q, self.padding_value))


class PartQNetwork(QNetwork):
    """SB3's ``QNetwork`` with :class:`PartQHead` instead of an MLP over the flattened features."""

    def __init__(self, *args: Any, padding_value: float = -1.0, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        fe = self.features_extractor
        if not isinstance(fe, GraphFeaturesExtractor):
            raise TypeError("GraphDQNPolicy needs features_extractor_class=GraphFeaturesExtractor")
        self.q_net = PartQHead(fe.num_parts, fe.channels, padding_value=padding_value)


class GraphDQNPolicy(DQNMultiInputPolicy):
    """DQN's ``MultiInputPolicy`` with the graph extractor and per-part Q-values.

    :param padding_value: Q-value of padding slots (default -1, the failure reward of the env's defaults).
    """

    def __init__(self, *args: Any, padding_value: float = -1.0, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", GraphFeaturesExtractor)
        self._padding_value = float(padding_value)
        super().__init__(*args, **kwargs)

    def make_q_net(self) -> PartQNetwork:
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return PartQNetwork(**net_args, padding_value=self._padding_value).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["padding_value"] = self._padding_value
        return data
