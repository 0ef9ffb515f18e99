"""The 3D level's graph inputs for the RL baselines: what the graph extractor reads beyond ``AssemblySeq3D-v0``'s
observation, computed from the assembly exactly as behaviour cloning computes them (:mod:`agents.graph_data3d`).

``AssemblySeq3D-v0`` observes the 3D graph (surfaces, relation matrix and axes), each part's pose and its
``[stable, held]`` flags; the relational network's geometric inputs also need each part's on-table flag, each
surface's normal and face centre in the robot base frame and the contact of each pair of parallel faces
(:data:`GRAPH_KEYS_3D`). They depend on the assembly only, so they are built once per episode from
``info["assembly"]`` (:func:`graph_inputs_3d`) and added to every observation of the episode
(:class:`GraphInputs3D`, the training envs' wrapper; :class:`agents.rl.RLPolicy` adds them itself when it acts
on a plain ``AssemblySeq3D-v0`` env). They are not rebuilt from the observation: the faces' world rectangles are
not in it (a robot base with a yaw turns the axis-aligned boxes in the base frame), and building them from the
assembly costs ~0.7 ms per episode (3-7 parts, one core at load 3), against ~2.5 ms for the whole
:func:`~agents.graph_data3d.tensors_from_assembly3d` and ~0.06 ms per env step.

* :data:`ENV_IDS` -- the env of each level; :func:`level_of` -- the level of an assembly or record,
  :func:`items_level` -- of a sequence of them, :func:`obs_level` -- of an observation.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["ENV_IDS", "GRAPH_KEYS_3D", "level_of", "items_level", "obs_level", "graph_inputs_3d", "graph_spaces_3d",
           "GraphInputs3D", "env_class"]

ENV_IDS = {"flat": "AssemblySeq-v0", "frames3d": "AssemblySeq3D-v0"}
"""The registered env of each level."""
GRAPH_KEYS_3D = ("part_on_table", "surface_workspace", "surface_contact")
"""Observation keys the 3D graph extractor reads that ``AssemblySeq3D-v0`` does not give: ``part_on_table`` (P,)
int8, ``surface_workspace`` (M, 6) ``[nx, ny, nz, x, y, z]`` [m] and ``surface_contact`` (M, M, 3) ``[touching,
overlap_a, overlap_b]`` [m] (:func:`agents.graph_data3d.surface_pose_3d_m`, ``surface_contact_3d_m``)."""


def level_of(item: Any) -> str:
    """``"flat"`` or ``"frames3d"``: the level of an assembly or of a record with ``.assembly``."""
    return getattr(getattr(item, "assembly", item), "level", "flat")


def items_level(items: Sequence | None, where: str = "train_rl") -> str:
    """The level of a sequence of assemblies or records (``"flat"`` when None or empty); a list or tuple of mixed
    levels is refused (of another sequence, e.g. an expert dataset, the first record tells)."""
    if items is None:
        return "flat"
    if not isinstance(items, (list, tuple)):
        first = next(iter(items), None)
        return "flat" if first is None else level_of(first)
    levels = {level_of(x) for x in items}
    if len(levels) > 1:
        raise ValueError(f"{where}: the assemblies mix the levels {sorted(levels)}; train and evaluate on one level")
    return levels.pop() if levels else "flat"


def obs_level(obs: Mapping[str, Any]) -> str:
    """The level of an env observation (``AssemblySeq3D-v0``'s carries ``surface_relation_axis``)."""
    return "frames3d" if "surface_relation_axis" in obs else "flat"


def env_class(level: str):
    """The env class of ``level``."""
    if level == "frames3d":
        from asp_gym.envs.assembly_seq3d import AssemblySeq3DEnv

        return AssemblySeq3DEnv
    from asp_gym.envs.assembly_seq import AssemblySeqEnv

    return AssemblySeqEnv


def graph_spaces_3d(max_parts: int) -> dict[str, spaces.Space]:
    """The spaces of :data:`GRAPH_KEYS_3D` for ``max_parts`` part slots (six surface slots per part)."""
    from asp_gym.geometry import MAX_DISTANCE_M
    from asp_gym.graph3d import SURFACES_PER_PART_3D

    p, d = int(max_parts), MAX_DISTANCE_M
    m = SURFACES_PER_PART_3D * p
    return {"part_on_table": spaces.MultiBinary(p),
            "surface_workspace": spaces.Box(-d, d, (m, 6), np.float32),
            "surface_contact": spaces.Box(0.0, d, (m, m, 3), np.float32)}


def graph_inputs_3d(assembly, robot, max_parts: int) -> dict[str, np.ndarray]:
    """The arrays of :data:`GRAPH_KEYS_3D` of a 3D assembly (or record), zero-padded to ``max_parts`` slots,
    read-only; ``robot``: the base frame of the surface poses (a :class:`~asp_gym.sim.RobotSpec` or name)."""
    from agents.graph_data3d import surface_contact_3d_m, surface_pose_3d_m
    from asp_gym.graph3d import SURFACES_PER_PART_3D

    assembly = getattr(assembly, "assembly", assembly)
    n, p = assembly.num_parts, int(max_parts)
    if n > p:
        raise ValueError(f"the assembly has {n} parts, more than max_parts={p} slots; use max_parts={n} or more")
    m, k = SURFACES_PER_PART_3D * p, SURFACES_PER_PART_3D * n
    out = {"part_on_table": np.zeros(p, np.int8), "surface_workspace": np.zeros((m, 6), np.float32),
           "surface_contact": np.zeros((m, m, 3), np.float32)}
    out["part_on_table"][:n] = assembly.on_table
    out["surface_workspace"][:k] = surface_pose_3d_m(assembly, robot)
    out["surface_contact"][:k, :k] = surface_contact_3d_m(assembly)
    for v in out.values():
        v.setflags(write=False)
    return out


class GraphInputs3D(gym.Wrapper):
    """Adds :data:`GRAPH_KEYS_3D` to every observation of an ``AssemblySeq3D-v0`` env (from ``info["assembly"]``
    at each reset; the last ``cache_size`` assemblies' arrays are kept).

    :param env: an ``AssemblySeq3D-v0`` env (wrapped or not).
    :param cache_size: assemblies whose arrays are kept (an LRU; a training set of 3-7 part assemblies holds
        ~25 kB of them per assembly at ``max_parts=7``).
    """

    def __init__(self, env: gym.Env, cache_size: int = 512) -> None:
        super().__init__(env)
        base = env.unwrapped
        if getattr(base, "level", "flat") != "frames3d":
            raise ValueError("GraphInputs3D: wraps an AssemblySeq3D-v0 env")
        self._robot, self._max_parts = base.robot, base.max_parts
        self.observation_space = spaces.Dict({**env.observation_space.spaces, **graph_spaces_3d(base.max_parts)})
        self._cache: OrderedDict[int, tuple[Any, dict[str, np.ndarray]]] = OrderedDict()
        self._cache_size = int(cache_size)
        self._current: dict[str, np.ndarray] = {}

    def _inputs(self, assembly) -> dict[str, np.ndarray]:
        key = id(assembly)
        item = self._cache.get(key)
        if item is not None and item[0] is assembly:  # the object is kept, so its id is not reused meanwhile
            self._cache.move_to_end(key)
            return item[1]
        arrays = graph_inputs_3d(assembly, self._robot, self._max_parts)
        self._cache[key] = (assembly, arrays)
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return arrays

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._current = self._inputs(info["assembly"])
        return {**obs, **self._current}, info

    def step(self, action):
        obs, reward, term, trunc, info = self.env.step(action)
        return {**obs, **self._current}, reward, term, trunc, info
