"""A cache of the graph network's state-independent surface embeddings per assembly, for inference.

During a rollout the weights are fixed and each env keeps its assembly for a whole episode, so the
network's state-independent surface blocks (:meth:`GraphAssemblyNetwork.shared_surfaces
<agents.model.GraphAssemblyNetwork.shared_surfaces>`, the bulk of a forward pass: O(M^2) per assembly)
need to run once per episode rather than once per step. The cache is used only without autograd and in
eval mode (no dropout), and it empties itself whenever a parameter of the network changes (an optimizer
step or ``load_state_dict``: torch counts in-place changes per tensor).
"""

from __future__ import annotations

import torch
from torch import Tensor

from agents.graph_data import DenseBatch

__all__ = ["SharedSurfaceCache", "STATIC_KEYS"]

STATIC_KEYS = ("part_mask", "surface_mask", "surface_features", "surface_part", "surface_relation",
               "surface_workspace", "surface_contact", "part_workspace", "surface_relation_axis", "part_pose",
               "part_on_table")
"""Observation keys that depend on the assembly only (``part_features`` too, except its flag column; the 3D
level's ``part_status`` depends on the state)."""


class SharedSurfaceCache:
    """State-independent surface embeddings ``(m, C)`` per assembly, keyed by the assembly's observation.

    :param max_items: assemblies kept at most (the cache empties when full; an entry holds the
        assembly's ~4,200 observation values for the exact check and its (m, C) embeddings, ~20 kB).
    """

    def __init__(self, max_items: int = 1024) -> None:
        self.max_items = int(max_items)
        self._items: dict[float, tuple[Tensor, Tensor]] = {}
        self._version: tuple[int, ...] | None = None
        self._projection: Tensor | None = None
        self.hits = self.misses = 0

    def clear(self) -> None:
        self._items.clear()

    def __len__(self) -> int:
        return len(self._items)

    def shared(self, network, obs: dict[str, Tensor], batch: DenseBatch, first: Tensor) -> Tensor:
        """``network.shared_surfaces(batch)`` (G, M, C), from the cache where it holds an assembly.

        :param obs: the batch's observations (float tensors, as the extractor gets them).
        :param batch: their :class:`DenseBatch` (G assemblies).
        :param first: (G,) an observation of each assembly of ``batch``.
        """
        version = tuple(p._version for p in network.parameters())
        if version != self._version or len(self._items) >= self.max_items:
            self._items.clear()
            self._version = version
        rows = _static_rows(obs, first)
        if self._projection is None or self._projection.shape[0] != rows.shape[1]:
            gen = torch.Generator().manual_seed(1)  # a fixed random projection of the values to one key
            self._projection = torch.rand(rows.shape[1], generator=gen, dtype=torch.float64) + 0.5
        keys = (rows.double() @ self._projection).tolist()
        found: list[Tensor | None] = []
        for key, row in zip(keys, rows, strict=True):
            item = self._items.get(key)
            found.append(item[1] if item is not None and torch.equal(item[0], row) else None)
        missing = [g for g, f in enumerate(found) if f is None]
        self.hits += len(found) - len(missing)
        self.misses += len(missing)
        if missing:
            idx = torch.tensor(missing)
            sub = DenseBatch(x_surface=batch.x_surface[idx], relation=batch.relation[idx],
                             surface_mask=batch.surface_mask[idx], surface_part=batch.surface_part[idx],
                             graph_index=torch.zeros(0, dtype=torch.long), x_part=batch.x_part[:0],
                             part_mask=batch.part_mask[:0])
            fresh = network.shared_surfaces(sub)
            counts = batch.surface_mask[idx].sum(1).tolist()
            for k, g in enumerate(missing):
                found[g] = fresh[k, : max(int(counts[k]), 1)].clone()
                self._items[keys[g]] = (rows[g].clone(), found[g])
        m = batch.x_surface.shape[1]
        return torch.stack([torch.nn.functional.pad(h[:m], (0, 0, 0, m - min(h.shape[0], m))) for h in found])


def _static_rows(obs: dict[str, Tensor], first: Tensor) -> Tensor:
    """(G, D) the assembly-dependent observation values of the observations ``first``, full width."""
    cols = [obs[k][first].flatten(1) for k in STATIC_KEYS if k in obs]
    cols.append(obs["part_features"][first][..., 1:].flatten(1))
    return torch.cat(cols, dim=1)

