"""A trained RL model's observation from any env observation of its level and robot (:class:`ModelInputs`).

A policy acts on any ``AssemblySeq-v0`` (flat level) or ``AssemblySeq3D-v0`` (3D level) env of its robot, not only
on one made with its training options: the inputs the training env added and the observation lacks are computed
from ``info["assembly"]`` and the policy's robot exactly as the training env computed them (flat level: the
workspace and geometry inputs of ``workspace_features`` / ``geometry_features``, :data:`COMPUTED_INPUTS`; 3D
level: the graph extractor's inputs of :mod:`agents.rl.inputs3d` and ``part_workspace``, :data:`COMPUTED_INPUTS_3D`),
other padding sizes (``max_parts``) are padded or cut, and inputs the model does not read are dropped. An
observation of the other level is refused in one line.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

import numpy as np

from agents.rl.inputs3d import ENV_IDS, GRAPH_KEYS_3D, graph_inputs_3d, obs_level

__all__ = ["ModelInputs", "COMPUTED_INPUTS", "COMPUTED_INPUTS_3D", "fit_array"]

COMPUTED_INPUTS = {"part_workspace": "workspace_features", "surface_workspace": "geometry_features",
                   "surface_contact": "geometry_features"}
"""Flat level: observation inputs a policy computes itself when the env does not give them: ``{key: the env option
that adds it}``."""
COMPUTED_INPUTS_3D = (*GRAPH_KEYS_3D, "part_workspace")
"""3D level: observation inputs a policy computes itself from ``info["assembly"]`` (``part_workspace`` from
``part_pose``)."""


class ModelInputs:
    """Builds a model's observations from any env observation of its level and robot.

    :param space: the model's observation space (the training env's).
    :param level: the model's level (``"flat"`` or ``"frames3d"``).
    :param cache_size: assemblies whose computed inputs are kept (an LRU keyed by assembly).
    """

    def __init__(self, space, level: str = "flat", cache_size: int = 256) -> None:
        self.shapes = {k: tuple(v.shape) for k, v in space.spaces.items()}
        self.dtypes = {k: np.dtype(v.dtype) for k, v in space.spaces.items()}
        self.level = level
        self.num_parts = self.shapes["part_mask"][0]
        self.num_surfaces = self.shapes["surface_mask"][0]
        self.robot = None
        self.cache: OrderedDict[Any, dict[str, np.ndarray]] = OrderedDict()
        self.cache_size = int(cache_size)

    def __call__(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any], robot) -> dict[str, np.ndarray]:
        """The model's observation of ``obs``; computed inputs use ``robot``'s base frame."""
        if all(k in obs and np.shape(obs[k]) == shape for k, shape in self.shapes.items()) and len(obs) == len(
                self.shapes):
            return dict(obs)  # an observation of an env with the training options
        level = obs_level(obs)
        if level != self.level:
            raise ValueError(f"RLPolicy: this policy was trained on the {self.level!r} level ({ENV_IDS[self.level]}), "
                             f"the observation is of the {level!r} level ({ENV_IDS[level]}); act on a "
                             f"{ENV_IDS[self.level]} env, or train a policy on a {level} dataset")
        pmask = np.asarray(obs["part_mask"]).astype(bool)
        n, m = int(pmask.sum()), int(np.asarray(obs["surface_mask"]).astype(bool).sum())
        if n > self.num_parts:
            raise ValueError(f"RLPolicy: the assembly has {n} parts, but this policy was trained with "
                             f"max_parts={self.num_parts} (its action space); train it with env_kwargs "
                             f"max_parts={n} or more to act on it")
        out = {k: fit_array(np.asarray(obs[k]), shape) for k, shape in self.shapes.items() if k in obs}
        missing = [k for k in self.shapes if k not in out]
        if missing:
            if robot is not self.robot:  # the computed inputs are those of one robot
                self.robot = robot
                self.cache.clear()
            out.update(self._computed(obs, info, missing, n, m))
        return {k: out[k] for k in self.shapes}

    def _computed(self, obs, info, keys: list[str], n: int, m: int) -> dict[str, np.ndarray]:
        known = COMPUTED_INPUTS_3D if self.level == "frames3d" else COMPUTED_INPUTS
        unknown = [k for k in keys if k not in known]
        if unknown:
            raise ValueError(f"RLPolicy: the observation lacks {unknown}, which this policy reads and cannot "
                             f"compute; act on an {ENV_IDS[self.level]} env")
        if self.level == "frames3d" and keys == ["part_workspace"]:
            return {"part_workspace": self._part_workspace_3d(obs)}
        assembly = info.get("assembly")
        assembly = getattr(assembly, "assembly", assembly)  # a record with its table
        if assembly is None:
            if self.level == "frames3d":
                raise ValueError(f"RLPolicy: the observation lacks {keys} and info has no 'assembly' to compute them "
                                 f"from; pass the info the env returned with it (AssemblySeq3D-v0 puts the assembly "
                                 f"there)")
            return self._from_part_workspace(obs, keys, n, m)
        part_types = np.rint(np.asarray(obs["part_features"], dtype=np.float32)[:n, 1]).astype(np.int64)
        if assembly.num_parts != n or not np.array_equal(assembly.part_types, part_types):
            raise ValueError(f"RLPolicy: info['assembly'] ({assembly.num_parts} parts) is not the assembly of the "
                             f"observation ({n} parts, types {part_types.tolist()}); pass the info the env returned "
                             f"with this observation")
        cached = self.cache.get(assembly)
        if cached is None:
            cached = {}
        else:
            self.cache.move_to_end(assembly)
        new = [k for k in keys if k not in cached]
        if new:
            for k, v in self._compute(assembly, obs, new).items():
                cached[k] = fit_array(v, self.shapes[k], self.dtypes[k])
                cached[k].setflags(write=False)
            self.cache[assembly] = cached
            if len(self.cache) > self.cache_size:
                self.cache.popitem(last=False)
        return {k: cached[k] for k in keys}

    def _compute(self, assembly, obs, keys: list[str]) -> dict[str, np.ndarray]:
        """The inputs ``keys`` of ``assembly``, as the training env computed them."""
        if self.level == "frames3d":
            arrays = graph_inputs_3d(assembly, self.robot, assembly.num_parts)
            if "part_workspace" in keys:
                arrays["part_workspace"] = self._part_workspace_3d(obs)
            return {k: arrays[k] for k in keys}
        from asp_gym.geometry import part_workspace_m, surface_contact_m, surface_workspace_m

        compute = {"part_workspace": lambda: part_workspace_m(assembly, self.robot),
                   "surface_workspace": lambda: surface_workspace_m(assembly, self.robot),
                   "surface_contact": lambda: surface_contact_m(assembly)}
        return {k: compute[k]() for k in keys}

    def _part_workspace_3d(self, obs) -> np.ndarray:
        """``AssemblySeq3D-v0``'s ``part_workspace`` ``[radius, x, y]`` [m] from its ``part_pose`` (the env's
        float32 arithmetic)."""
        pose = np.asarray(obs["part_pose"], dtype=np.float32)
        ws = np.column_stack([np.hypot(pose[:, 0], pose[:, 1]), pose[:, 0], pose[:, 1]]).astype(np.float32)
        return fit_array(ws, self.shapes["part_workspace"], self.dtypes["part_workspace"])

    def _from_part_workspace(self, obs, keys: list[str], n: int, m: int) -> dict[str, np.ndarray]:
        """The face geometry rebuilt from ``obs["part_workspace"]`` (an env with ``workspace_features``
        only); anything else needs ``info["assembly"]``."""
        if "part_workspace" in keys or "part_workspace" not in obs:
            options = " and ".join(sorted({f"{COMPUTED_INPUTS[k]}=True" for k in keys}))
            raise ValueError(f"RLPolicy: the observation lacks {keys} and info has no 'assembly' to compute them "
                             f"from; pass the info the env returned with it (AssemblySeq-v0 puts the assembly "
                             f"there), or make the env with {options} (as the training env was)")
        from asp_gym.geometry import geometry_from_part_workspace, surface_contact_m, surface_workspace_m

        pf = np.asarray(obs["part_features"], dtype=np.float32)[:n]
        stype = np.rint(np.asarray(obs["surface_features"], dtype=np.float32)[:m, 0]).astype(np.int64)
        spart = np.rint(np.asarray(obs["surface_part"])[:m]).astype(np.int64)
        rel = np.asarray(obs["surface_relation"], dtype=np.float32)[:m, :m]
        geom = geometry_from_part_workspace(np.asarray(obs["part_workspace"], dtype=np.float32)[:n],
                                            np.rint(pf[:, 1]).astype(np.int64), stype, spart, rel, self.robot)
        compute = {"surface_workspace": lambda: surface_workspace_m(geom, self.robot),
                   "surface_contact": lambda: surface_contact_m(geom)}
        return {k: fit_array(compute[k](), self.shapes[k], self.dtypes[k]) for k in keys}


def fit_array(a: np.ndarray, shape: tuple[int, ...], dtype=None) -> np.ndarray:
    """``a`` zero-padded or cut to ``shape`` along every axis (cuts drop only padding: the caller checks)."""
    dtype = a.dtype if dtype is None else dtype
    if a.shape == tuple(shape) and a.dtype == dtype:
        return a
    out = np.zeros(shape, dtype=dtype)
    common = tuple(slice(0, min(s, t)) for s, t in zip(a.shape, shape, strict=True))
    out[common] = a[common]
    return out
