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

from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor

from agents.graph_data import DenseBatch
from agents.rl.obs_batch import STATIC_KEYS

__all__ = ["SharedSurfaceCache", "STATIC_KEYS", "BY_COUNT_MIN"]

BY_COUNT_MIN = 17
"""Cache misses of at least this many assemblies run the state-independent layers per surface count
(``by_count``); fewer run padded in one pass (measured on 16-env rollouts: 3.3-4.1 ms per inference call against
4.4-4.8 ms, load ~4)."""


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

    def lookup(self, network, keys: list[bytes], num_parts: Tensor, graphs: Callable[[Tensor], DenseBatch],
               n: int, m: int) -> tuple[Tensor, Tensor | None]:
        """``(network.shared_surfaces(...) (G, m, C), network.pair_features(...) (G, n, n, P) or None)`` of G
        assemblies, from the cache where it holds them (None: the network has no pair encoder).

        :param keys: (G,) the assemblies' keys (:func:`agents.rl.obs_batch.assembly_groups`).
        :param num_parts: (G,) each assembly's part count.
        :param graphs: ``graphs(indices)``, the :class:`DenseBatch` of those of the G assemblies (only the ones
            missing from the cache are converted).
        :param n: part slots of the result.
        :param m: surface slots of the result.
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
            self._compute(network, graphs(torch.tensor(missing)), [keys[g] for g in missing],
                          num_parts[missing].tolist(), n)
            found = [self._items[key] for key in keys]
        shared = torch.stack([F.pad(h[:m], (0, 0, 0, m - min(h.shape[0], m))) for h, _ in found])
        if found[0][1] is None:
            return shared, None
        pairs = torch.stack([F.pad(e[:n, :n], (0, 0, 0, n - min(e.shape[0], n), 0, n - min(e.shape[0], n)))
                             for _, e in found])
        return shared, pairs

    def _compute(self, network, sub: DenseBatch, keys: list[bytes], parts: list[int], n: int) -> None:
        """Run the state-independent layers on the assemblies of ``sub`` and keep them (at their own size)."""
        by_count = len(keys) >= BY_COUNT_MIN
        shared = network.shared_surfaces(sub, by_count)
        pairs = network.pair_features(shared, sub, n, by_count) if network.pair is not None else None
        counts = sub.surface_mask.sum(1).tolist()
        for k, key in enumerate(keys):
            m_g, n_g = max(int(counts[k]), 1), max(int(parts[k]), 1)
            e = pairs[k, :n_g, :n_g].clone() if pairs is not None else None
            self._items[key] = (shared[k, :m_g].clone(), e)
