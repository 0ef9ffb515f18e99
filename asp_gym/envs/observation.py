"""The observation of ``AssemblySeq-v0``: its space and the padded arrays of an assembly at a state.

The arrays are the thesis's assembly graph (:mod:`asp_gym.graph`) and, on request, the geometry of
:mod:`asp_gym.geometry`, all lengths in metres; :class:`asp_gym.envs.AssemblySeqEnv` documents every key.
The state-independent arrays of an assembly are built once (:meth:`ObservationLayout.static`); an
observation at a state copies them and writes the assembled-flags (:meth:`ObservationLayout.observe`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from asp_gym.assembly import Assembly
from asp_gym.geometry import MAX_DISTANCE_M, part_workspace_m, surface_contact_m, surface_workspace_m
from asp_gym.graph import AssemblyGraph
from asp_gym.parts import MAX_SURFACES_PER_PART
from asp_gym.sim.robot import RobotSpec

__all__ = ["ObservationLayout"]


@dataclass(frozen=True)
class ObservationLayout:
    """Padding and optional keys of an observation.

    :param max_parts: part slots ``P``; surfaces get ``M = 4 P`` slots.
    :param robot: the :class:`~asp_gym.sim.RobotSpec` whose base frame the workspace keys use.
    :param workspace_features: add ``part_workspace``.
    :param geometry_features: add ``surface_workspace`` and ``surface_contact``.
    """

    max_parts: int
    robot: RobotSpec
    workspace_features: bool = False
    geometry_features: bool = False

    @property
    def max_surfaces(self) -> int:
        return MAX_SURFACES_PER_PART * self.max_parts

    def space(self) -> spaces.Dict:
        """The ``Dict`` observation space (bounds: lengths within :data:`~asp_gym.geometry.MAX_DISTANCE_M`)."""
        p, m, d = self.max_parts, self.max_surfaces, MAX_DISTANCE_M
        obs = {
            "part_features": spaces.Box(0.0, float(max(2, p - 1)), (p, 3), np.float32),
            "part_mask": spaces.MultiBinary(p),
            "surface_features": spaces.Box(0.0, float(max(4, m - 1)), (m, 2), np.float32),
            "surface_mask": spaces.MultiBinary(m),
            "surface_part": spaces.Box(0, p - 1, (m,), np.int64),
            "surface_relation": spaces.Box(-1.0, d, (m, m), np.float32),
        }
        if self.workspace_features:
            obs["part_workspace"] = spaces.Box(-d, d, (p, 3), np.float32)
        if self.geometry_features:
            obs["surface_workspace"] = spaces.Box(-d, d, (m, 4), np.float32)
            obs["surface_contact"] = spaces.Box(-d, d, (m, m, 4), np.float32)
        return spaces.Dict(obs)

    def static(self, assembly: Assembly) -> tuple[AssemblyGraph, dict[str, np.ndarray]]:
        """The graph of ``assembly`` and its padded state-independent arrays (read-only; flags of state 0)."""
        g = AssemblyGraph.from_assembly(assembly)
        n, k = g.num_parts, g.num_surfaces
        static = {
            "part_features": _padded((self.max_parts, 3), g.part_features(0)),
            "part_mask": _padded((self.max_parts,), np.ones(n), np.int8),
            "surface_features": _padded((self.max_surfaces, 2), g.surface_features()),
            "surface_mask": _padded((self.max_surfaces,), np.ones(k), np.int8),
            "surface_part": _padded((self.max_surfaces,), g.surface_part, np.int64),
            "surface_relation": _padded((self.max_surfaces,) * 2, g.relation),
        }
        if self.workspace_features:
            static["part_workspace"] = _padded((self.max_parts, 3), part_workspace_m(assembly, self.robot))
        if self.geometry_features:
            static["surface_workspace"] = _padded((self.max_surfaces, 4), surface_workspace_m(assembly, self.robot))
            static["surface_contact"] = _padded((self.max_surfaces, self.max_surfaces, 4), surface_contact_m(assembly))
        for v in static.values():
            v.setflags(write=False)
        return g, static

    @staticmethod
    def observe(static: dict[str, np.ndarray], num_parts: int, state: int) -> dict[str, np.ndarray]:
        """A fresh observation: copies of ``static`` with the assembled-flags of ``state``."""
        obs = {k: v.copy() for k, v in static.items()}
        flags = _assembled_flags(num_parts)
        obs["part_features"][:num_parts, 0] = (
            flags[state] if flags is not None else (state >> np.arange(num_parts)) & 1)
        return obs


def _padded(shape: tuple[int, ...], values: np.ndarray, dtype=np.float32) -> np.ndarray:
    """A zero array of ``shape`` with ``values`` in its leading corner."""
    out = np.zeros(shape, dtype)
    out[tuple(slice(0, s) for s in values.shape)] = values
    return out


_FLAG_TABLES: dict[int, np.ndarray] = {}


def _assembled_flags(n: int) -> np.ndarray | None:
    """(2**n, n) float32 assembled-flags of every state of n parts (n <= 12; None above: computed per step)."""
    table = _FLAG_TABLES.get(n)
    if table is None and n <= 12:
        states = np.arange(1 << n)[:, None]
        table = _FLAG_TABLES[n] = ((states >> np.arange(n)[None, :]) & 1).astype(np.float32)
        table.setflags(write=False)
    return table
