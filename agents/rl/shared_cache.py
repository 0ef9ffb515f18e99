"""A cache of the graph network's state-independent layers per assembly, for inference.

During a rollout the weights are fixed and each env keeps its assembly for a whole episode, so the
network's state-independent work -- the surface blocks (:meth:`GraphAssemblyNetwork.shared_surfaces
<agents.model.GraphAssemblyNetwork.shared_surfaces>`, O(M^2) per assembly) and the part-pair features of the
relational network (:meth:`GraphAssemblyNetwork.pair_features <agents.model.GraphAssemblyNetwork.pair_features>`)
-- needs to run once per episode rather than once per step. Entries are keyed by the exact bytes of the
assembly's observation arrays (:func:`agents.rl.obs_batch.assembly_groups`). The cache is used only without
autograd and in eval mode (no dropout), and it empties itself whenever a parameter of the network changes (an
optimizer step or ``load_state_dict``: torch counts in-place changes per tensor).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from agents.graph_data import DenseBatch
from agents.rl.obs_batch import STATIC_KEYS

__all__ = ["SharedSurfaceCache", "STATIC_KEYS"]


class SharedSurfaceCache:
    """State-independent surface embeddings ``(m, C)`` and pair features ``(n, n, P)`` per assembly.

    :param max_items: assemblies kept at most (the cache empties when full; an entry holds its key, the
        assembly's ~17 kB of observation bytes, and its embeddings, ~10 kB).
    """

    def __init__(self, max_items: int = 1024) -> None:
        self.max_items = int(max_items)
        self._items: dict[bytes, tuple[Tensor, Tensor | None]] = {}
        self._version: tuple[int, ...] | None = None
        self.hits = self.misses = 0

    def clear(self) -> None:
        self._items.clear()

    def __len__(self) -> int:
        return len(self._items)

    def lookup(self, network, batch: DenseBatch, keys: list[bytes], num_parts: Tensor) -> tuple[Tensor, Tensor | None]:
        """``(network.shared_surfaces(batch) (G, M, C), network.pair_features(...) (G, N, N, P) or None)``,
        from the cache where it holds an assembly (None: the network has no pair encoder).

        :param batch: a :class:`DenseBatch` of G assemblies.
        :param keys: (G,) the assemblies' keys (:func:`agents.rl.obs_batch.assembly_groups`).
        :param num_parts: (G,) each assembly's part count.
        """
        version = tuple(p._version for p in network.parameters())
        if version != self._version or len(self._items) >= self.max_items:
            self._items.clear()
            self._version = version
        found = [self._items.get(key) for key in keys]
        missing = [g for g, f in enumerate(found) if f is None]
        self.hits += len(found) - len(missing)
        self.misses += len(missing)
        if missing:
            self._compute(network, batch, keys, num_parts, missing, found)
        m, n = batch.x_surface.shape[1], batch.x_part.shape[1]
        shared = torch.stack([F.pad(h[:m], (0, 0, 0, m - min(h.shape[0], m))) for h, _ in found])
        if found[0][1] is None:
            return shared, None
        pairs = torch.stack([F.pad(e[:n, :n], (0, 0, 0, n - min(e.shape[0], n), 0, n - min(e.shape[0], n)))
                             for _, e in found])
        return shared, pairs

    def _compute(self, network, batch: DenseBatch, keys: list[bytes], num_parts: Tensor, missing: list[int],
                 found: list) -> None:
        """Run the state-independent layers on the ``missing`` assemblies and keep them (at their own size)."""
        idx = torch.tensor(missing)
        n = batch.x_part.shape[1]
        sub = DenseBatch(x_surface=batch.x_surface[idx], relation=batch.relation[idx],
                         surface_mask=batch.surface_mask[idx], surface_part=batch.surface_part[idx],
                         graph_index=torch.zeros(0, dtype=torch.long), x_part=batch.x_part[:0],
                         part_mask=batch.part_mask[:0])
        shared = network.shared_surfaces(sub)
        pairs = network.pair_features(shared, sub, n) if network.pair is not None else None
        counts = batch.surface_mask[idx].sum(1).tolist()
        parts = num_parts[idx].tolist()
        for k, g in enumerate(missing):
            m_g, n_g = max(int(counts[k]), 1), max(int(parts[k]), 1)
            e = pairs[k, :n_g, :n_g].clone() if pairs is not None else None
            found[g] = (shared[k, :m_g].clone(), e)
            self._items[keys[g]] = found[g]
