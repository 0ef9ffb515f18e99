"""One size guard for every network, flow and RL buffer built from a checkpoint or a config.

A checkpoint loads "safely" (``weights_only=True``: nothing in it runs), but its *config* says how big a
model to build: ``hidden: 16384, layers: 64`` in a validity model's config would be built until memory
runs out. So every config is measured before anything is allocated. The sizes are computed exactly from
the config (no module is built to count them; tests check the formulas against built modules):

* :func:`network_size` for the Graph Assembly Network (:class:`~agents.model.NetworkConfig`; BC policies,
  the feasibility scorers' networks, the RL graph extractor);
* :func:`~agents.validity_model.validity_model_size` for the learned validity model (defined there, next to
  its input sizes; :class:`~agents.validity_model.ValidityModelConfig`);
* :func:`flow_size` for the RealNVP flow (:class:`~agents.feasibility.config.FlowConfig`; at config time
  with the smallest input, 1 feature, so the check is a lower bound that needs no data; exactly when the
  flow is built);
* :func:`rl_buffer_bytes` for SB3's rollout and replay buffers, which are allocated up front.

The bounds, and why:

* :data:`MAX_PARAMETERS` = 2**26 (67,108,864) trainable parameters. The largest model this code is
  documented to train is the thesis's flow (``FlowConfig(num_layers=749, hidden=94)``: 36.8M parameters
  on 94 latent features, 16.8M on the thesis's own inputs, Table 4.2); the default networks have
  0.05M-0.2M. Training holds the weights, their gradients and Adam's two moments, 16 bytes per
  parameter: 1 GiB at the bound, which a CPU machine still trains.
* :data:`MAX_LAYERS` = 16,384 linear or attention layers: about three times the thesis flow's 4,494 (749
  couplings of 6 linear layers), so that building a model never means creating millions of tiny modules
  (a model with few parameters can still be very deep).
* :data:`MAX_BUFFER_BYTES` = 16 GiB of rollout or replay buffer (SB3 allocates them as whole arrays before
  the first step): the defaults need 17 MB (MaskablePPO, 16 envs of 7 parts) and 0.7 GB (DQN).

Each check raises :class:`ModelSizeError` (a ValueError: exit status 2 on the command line, and a
:class:`~agents.checkpoint.CheckpointError` naming the file when the config comes from a checkpoint).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from asp_gym.errors import AspGymError

__all__ = ["MAX_PARAMETERS", "MAX_LAYERS", "MAX_BUFFER_BYTES", "ModelSizeError", "check_model_size",
           "network_size", "flow_size", "mlp_size", "rl_buffer_bytes",
           "check_rl_buffers", "check_rl_config_buffers"]

MAX_PARAMETERS = 2 ** 26
"""Largest trainable parameter count of any model built from a config (see the module docstring)."""
MAX_LAYERS = 16_384
"""Largest number of linear / attention layers of any model built from a config."""
MAX_BUFFER_BYTES = 16 * 2 ** 30
"""Largest RL rollout or replay buffer [bytes]."""


class ModelSizeError(AspGymError, ValueError):
    """A config asks for a model or a buffer beyond the size guard's bounds (the message says which field
    to lower)."""


def check_model_size(where: str, size: tuple[int, int], fields: str) -> None:
    """Raise :class:`ModelSizeError` unless ``size = (parameters, layers)`` is within the bounds.

    :param where: what is built, for the message (e.g. ``"ValidityModelConfig(hidden=16384, layers=64)"``).
    :param size: ``(trainable parameters, linear layers)`` of the model.
    :param fields: the fields that set the size, named in the advice.
    """
    params, layers = size
    if params > MAX_PARAMETERS:
        raise ModelSizeError(f"{where}: a model of {params:,} parameters is above the size guard's "
                             f"{MAX_PARAMETERS:,} (agents.size_guard.MAX_PARAMETERS); lower {fields}")
    if layers > MAX_LAYERS:
        raise ModelSizeError(f"{where}: a model of {layers:,} layers is above the size guard's {MAX_LAYERS:,} "
                             f"(agents.size_guard.MAX_LAYERS); lower {fields}")


def _linear(cin: int, cout: int, bias: bool = True) -> int:
    return cin * cout + (cout if bias else 0)


def mlp_size(cin: int, hidden: int, layers: int, cout: int = 1) -> tuple[int, int]:
    """``(parameters, linear layers)`` of ``layers`` hidden ``Linear`` layers of width ``hidden`` on ``cin``
    inputs and a ``Linear(hidden, cout)`` output.

    :param cin: input size.
    :param hidden: hidden width.
    :param layers: hidden layers.
    :param cout: output size.
    """
    params = _linear(cin, hidden) + (layers - 1) * _linear(hidden, hidden) + _linear(hidden, cout)
    return params, layers + 1


def flow_size(features: int, config: Any) -> tuple[int, int]:
    """``(parameters, linear layers)`` of a :class:`~agents.feasibility.flow.DensityFlow` over ``features``
    dimensions with :class:`~agents.feasibility.config.FlowConfig` ``config`` (affine couplings with
    alternating masks, each conditioner an nflows ``ResidualNet``, and the learned diagonal Gaussian).

    :param features: input dimension (>= 1).
    :param config: the flow's config.
    """
    h, blocks = config.hidden, config.blocks
    params = 2 * features  # the base distribution's mean and log-scale
    for i in range(2 if config.num_layers > 1 else 1):  # the two mask parities
        transformed = 1 if features == 1 else len(range(i % 2, features, 2))
        cin = max(features - transformed, 1)
        net = _linear(cin, h) + blocks * 2 * _linear(h, h) + _linear(h, 2 * transformed)
        params += net * (config.num_layers // 2 + (config.num_layers % 2 if i == 0 else 0))
    return params, config.num_layers * (2 + 2 * blocks)


def network_size(config: Any) -> tuple[int, int]:
    """``(parameters, layers)`` of a :class:`~agents.model.GraphAssemblyNetwork` of
    :class:`~agents.model.NetworkConfig` ``config`` (in closed form: no loop over the blocks, so a
    hostile block count costs nothing to measure)."""
    c, hc = config.hidden_channels, config.heads * config.hidden_channels
    feats = config.features
    fs, fp, ed = feats.surface_dim, feats.part_dim, feats.edge_dim
    norm = 2 * c if config.norm in ("instance", "layer") and config.norm_affine else 0
    sb, pb = config.surface_blocks, config.part_blocks
    # a GATv2 block (concat=False) on inputs of width cin_src / cin_dst: lin_l and lin_r (with bias),
    # att, lin_edge (no bias) and the output bias; the first block reads the node inputs, the last
    # state_blocks surface blocks one more channel (the assembled-flag)
    surface_inputs = fs + (sb - 1) * c + config.state_blocks
    params = 2 * hc * surface_inputs + sb * (2 * hc + hc + ed * hc + c + norm)
    part_inputs = fp + (pb - 1) * c
    params += pb * (c * hc + hc) + hc * part_inputs + pb * (hc + hc + c + norm)
    layers = 4 * (sb + pb)
    if config.relation_layers:
        first_state = sb - config.state_blocks
        cs = c if first_state > 0 else fs
        p = config.pair_channels
        params += _linear(cs, p) + _linear(cs, p, False) + _linear(ed, p, False) + _linear(p, p)
        rhc = config.relation_heads * (c // config.relation_heads)
        cin = c + 1
        params += config.relation_layers * (3 * _linear(cin, rhc) + _linear(p, rhc, False) + _linear(rhc, c)
                                            + _linear(cin, c) + 2 * c)
        layers += 4 + 6 * config.relation_layers
    return params + _linear(c, 1), layers + 1


def rl_buffer_bytes(algo: str, config: Any, n_envs: int, observation_space: Any) -> int:
    """Bytes of the observations SB3 stores for ``algo`` (its largest allocation): the rollout buffer of
    ``n_steps * n_envs`` observations (PPO, MaskablePPO, with the action masks), or the replay buffer of
    ``buffer_size`` observations and next observations (DQN); 4 bytes per value.

    :param algo: ``"ppo"``, ``"maskable_ppo"`` or ``"dqn"``.
    :param config: the :class:`~agents.rl.RLConfig`.
    :param n_envs: the number of vector envs.
    :param observation_space: the env's (Dict) observation space.
    """
    spaces: Mapping[str, Any] = getattr(observation_space, "spaces", {"obs": observation_space})
    per_obs = sum(math.prod(s.shape) for s in spaces.values())
    if algo == "dqn":
        return 4 * 2 * per_obs * int(config.buffer_size)
    mask = math.prod(spaces["part_mask"].shape) if "part_mask" in spaces and algo == "maskable_ppo" else 0
    return 4 * (per_obs + mask) * int(config.n_steps) * int(n_envs)


def check_rl_buffers(algo: str, config: Any, n_envs: int, observation_space: Any) -> None:
    """Raise :class:`ModelSizeError` when :func:`rl_buffer_bytes` is above :data:`MAX_BUFFER_BYTES`, or when a
    PPO rollout would hold fewer than 2 steps (SB3 needs 2 to normalize advantages); the message names the
    field to change."""
    nbytes = rl_buffer_bytes(algo, config, n_envs, observation_space)
    if nbytes > MAX_BUFFER_BYTES:
        field = (f"buffer_size={config.buffer_size}" if algo == "dqn"
                 else f"n_steps={config.n_steps} x n_envs={n_envs}")
        raise ModelSizeError(f"RLConfig: {field} needs a {nbytes / 2 ** 30:,.1f} GiB {algo} buffer, above the "
                             f"size guard's {MAX_BUFFER_BYTES // 2 ** 30} GiB (agents.size_guard.MAX_BUFFER_BYTES); "
                             f"lower {'buffer_size' if algo == 'dqn' else 'n_steps or n_envs'}")
    if algo != "dqn" and int(config.n_steps) * int(n_envs) < 2:
        raise ModelSizeError(f"RLConfig: n_steps={config.n_steps} x n_envs={n_envs} gives a rollout of fewer than "
                             "2 steps; PPO needs at least 2 (raise n_steps or n_envs)")


def check_rl_config_buffers(algo: str, config: Any) -> None:
    """:func:`check_rl_buffers` with the smallest observation (a 1-part env) and ``config.n_envs or 1`` envs:
    a lower bound that needs no dataset, for refusing a config before anything is loaded (training checks
    the exact size on its own envs).

    :param algo: ``"ppo"``, ``"maskable_ppo"`` or ``"dqn"``.
    :param config: the :class:`~agents.rl.RLConfig`.
    """
    from asp_gym.envs.assembly_seq import AssemblySeqEnv

    smallest = AssemblySeqEnv(min_parts=1, max_parts=1).observation_space
    nbytes = rl_buffer_bytes(algo, config, config.n_envs or 1, smallest)
    if nbytes > MAX_BUFFER_BYTES:
        check_rl_buffers(algo, config, config.n_envs or 1, smallest)
