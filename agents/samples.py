"""Imitation samples ``(assembly, state, multi-hot expert target)`` (thesis Eq. 4.10) from an expert dataset.

:func:`build_samples` turns :mod:`experts` records into a :class:`StateDataset`; its
:meth:`StateDataset.batches` yields the :class:`~agents.graph_data.DenseBatch` es training runs on.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np
import torch

from agents.features import FeatureConfig
from agents.graph_data import AssemblyTensors, DenseBatch, collate

__all__ = ["StateDataset", "build_samples"]


@dataclass
class StateDataset:
    """Imitation samples ``(assembly, state, expert target)`` (thesis Eq. 4.10).

    :param assemblies: the distinct assemblies, as tensors.
    :param graph_index: (S,) int64, the assembly of each sample.
    :param states: (S,) int64 bitmask states.
    :param targets: (S,) int64 bitmask multi-hot targets (the expert actions; 0 for an infeasible
        assembly's initial state in the binary setting).
    :param num_parts: (G,) int64 part count of each assembly.
    :param feasible: (G,) bool feasibility of each assembly.
    :param records: optional indices of the source records of each assembly.
    :param robot: the robot (a :class:`asp_gym.sim.RobotSpec`, or None for the default one) whose base
        frame the geometric inputs of ``assemblies`` use.
    """

    assemblies: list[AssemblyTensors]
    graph_index: np.ndarray
    states: np.ndarray
    targets: np.ndarray
    num_parts: np.ndarray
    feasible: np.ndarray
    records: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    robot: object = None

    def __len__(self) -> int:
        return int(self.states.shape[0])

    @property
    def num_assemblies(self) -> int:
        return len(self.assemblies)

    def subset(self, assembly_ids: Iterable[int]) -> StateDataset:
        """The samples of the given assemblies (re-indexed)."""
        ids = np.asarray(sorted(set(int(i) for i in assembly_ids)), dtype=np.int64)
        remap = -np.ones(len(self.assemblies), np.int64)
        remap[ids] = np.arange(len(ids))
        keep = remap[self.graph_index] >= 0
        recs = self.records[ids] if len(self.records) == len(self.assemblies) else np.zeros(0, np.int64)
        return StateDataset(
            assemblies=[self.assemblies[i] for i in ids],
            graph_index=remap[self.graph_index[keep]],
            states=self.states[keep],
            targets=self.targets[keep],
            num_parts=self.num_parts[ids],
            feasible=self.feasible[ids],
            records=recs,
            robot=self.robot,
        )

    def batches(
        self,
        batch_size: int,
        *,
        shuffle: bool = False,
        rng: np.random.Generator | None = None,
        features: FeatureConfig | None = None,
        generator: torch.Generator | None = None,
    ) -> Iterator[DenseBatch]:
        """Dense batches of about ``batch_size`` states built from whole assemblies.

        All samples of an assembly go into the same batch (so the state-independent surface layers run
        once per assembly); assemblies are added in (shuffled) order until the next would exceed
        ``batch_size`` states. Every sample appears exactly once per pass.
        """
        order = np.arange(len(self.assemblies))
        if shuffle:
            if rng is None:
                raise ValueError("StateDataset.batches(shuffle=True) needs rng (a seeded numpy Generator)")
            rng.shuffle(order)
        by_graph = _group(self.graph_index, len(self.assemblies))
        cur: list[int] = []
        count = 0
        for gid in order:
            size = len(by_graph[gid])
            if size == 0:
                continue
            if cur and count + size > batch_size:
                yield self._collate(cur, by_graph, features, generator, shuffle, rng)
                cur, count = [], 0
            cur.append(int(gid))
            count += size
        if cur:
            yield self._collate(cur, by_graph, features, generator, shuffle, rng)

    def _collate(self, gids, by_graph, features, generator, shuffle, rng) -> DenseBatch:
        rows = np.concatenate([by_graph[g] for g in gids])
        local = np.repeat(np.arange(len(gids)), [len(by_graph[g]) for g in gids])
        return collate(
            [self.assemblies[g] for g in gids],
            torch.from_numpy(local),
            torch.from_numpy(self.states[rows]),
            torch.from_numpy(self.targets[rows]),
            features,
            generator,
        )


def _group(index: np.ndarray, n: int) -> list[np.ndarray]:
    order = np.argsort(index, kind="stable")
    bounds = np.searchsorted(index[order], np.arange(n + 1))
    return [order[bounds[i]: bounds[i + 1]] for i in range(n)]


def build_samples(dataset, binary: bool = False, max_states_per_assembly: int | None = None,
                  seed: int = 0, robot=None, progress: bool = False) -> StateDataset:
    """Imitation samples from an :mod:`experts` dataset (any sequence of records with ``.assembly``,
    ``.feasible`` and ``.solution``).

    Every state on some complete expert sequence (``solution.expert_states()``) becomes one sample with
    the multi-hot target ``solution.expert_action_mask(state)``. Infeasible assemblies are skipped, or,
    with ``binary=True`` (the thesis's binary setting, Sec. 5.4.4 approach (a)), enter as their initial
    state with an all-zero target.

    :param dataset: the records.
    :param binary: include infeasible assemblies as described above.
    :param max_states_per_assembly: optional cap; larger state sets are subsampled (seeded), always
        keeping the initial state.
    :param seed: seed of that subsampling.
    :param robot: the robot whose base frame the geometric inputs use (default: ``dataset.robot`` when the
        dataset records one, else the default robot).
    :param progress: show a tqdm progress bar of the records (on stderr).
    """
    from tqdm.auto import tqdm

    if robot is None:
        robot = getattr(dataset, "robot", None)
    rng = np.random.default_rng(seed)
    assemblies: list[AssemblyTensors] = []
    gidx: list[np.ndarray] = []
    states: list[np.ndarray] = []
    targets: list[np.ndarray] = []
    nparts: list[int] = []
    feas: list[bool] = []
    recs: list[int] = []
    for r, rec in enumerate(tqdm(dataset, desc="build_samples", unit="asm", leave=False, disable=not progress,
                                 dynamic_ncols=True)):
        feasible = bool(rec.feasible)
        if feasible:
            sol = rec.solution
            st = [int(s) for s in sol.expert_states()]
            if max_states_per_assembly is not None and len(st) > max_states_per_assembly:
                rest = np.asarray([s for s in st if s != 0], dtype=np.int64)
                pick = rng.choice(len(rest), max_states_per_assembly - 1, replace=False)
                st = [0] + [int(x) for x in rest[np.sort(pick)]]
            tg = [int(sol.expert_action_mask(s)) for s in st]
        elif binary:
            st, tg = [0], [0]
        else:
            continue
        k = len(assemblies)
        assemblies.append(AssemblyTensors.from_assembly(rec.assembly, robot))
        gidx.append(np.full(len(st), k, np.int64))
        states.append(np.asarray(st, np.int64))
        targets.append(np.asarray(tg, np.int64))
        nparts.append(int(rec.assembly.num_parts))
        feas.append(feasible)
        recs.append(r)
    def cat(xs: list[np.ndarray]) -> np.ndarray:
        return np.concatenate(xs) if xs else np.zeros(0, np.int64)

    return StateDataset(
        assemblies=assemblies,
        graph_index=cat(gidx),
        states=cat(states),
        targets=cat(targets),
        num_parts=np.asarray(nparts, np.int64),
        feasible=np.asarray(feas, bool),
        records=np.asarray(recs, np.int64),
        robot=robot,
    )
