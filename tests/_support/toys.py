"""Tiny hand-built assemblies with synthetic validity tables, and reference implementations, shared by
the agents tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from asp_gym import Assembly, Part, PartType, ValidityTable

S, L, B = PartType.SHORT_PROFILE, PartType.LONG_PROFILE, PartType.ANGLE_BRACKET


def solve_table(table):
    import experts

    return experts.solve_table(table)


@dataclass
class ToyRecord:
    """The fields of an experts dataset Record that agents use."""

    assembly: Assembly
    table: ValidityTable
    solution: object
    feasible: bool
    num_parts: int
    num_sequences: int


def toy_assemblies() -> list[Assembly]:
    return [
        # T-joint: a long profile along y, a short profile butting against it, a bracket in the corner.
        Assembly((Part(L, 500, 0, 90), Part(S, 540, 0, 0), Part(B, 520, 20, 0))),
        # Three flush long profiles stacked in y.
        Assembly((Part(L, 500, 0, 0), Part(L, 500, 20, 0), Part(L, 500, -20, 0))),
        # A long profile with a short profile on each side and a bracket at its end.
        Assembly((Part(L, 500, 0, 0), Part(S, 500, 20, 0), Part(S, 500, -20, 0), Part(B, 600, 0, 0))),
        # An L corner of two long profiles with a bracket inside and a short profile extension.
        Assembly((Part(L, 500, 0, 0), Part(L, 580, 100, 90), Part(B, 560, 20, 0), Part(S, 620, 0, 0))),
    ]


def synthetic_table(assembly: Assembly, seed: int) -> ValidityTable:
    """Two grasp variants per part, each blocked by a random subset of the part's touching neighbours."""
    rng = np.random.default_rng(seed)
    n = assembly.num_parts
    touch = assembly.touching
    nb = np.array([sum(1 << j for j in range(n) if touch[i, j]) for i in range(n)], dtype=np.int64)
    blocked = np.zeros((n, 2), dtype=np.int64)
    for i in range(n):
        for k in range(2):
            blocked[i, k] = sum(1 << j for j in range(n) if touch[i, j] and rng.random() < 0.6)
    return ValidityTable(
        reachable=np.ones((n, 2), dtype=bool),
        blocked_by=blocked,
        neighbours=nb,
        first_allowed=np.array([p.type != B for p in assembly.parts]),
    )


def make_record(assembly: Assembly, table: ValidityTable) -> ToyRecord:
    sol = solve_table(table)
    return ToyRecord(assembly, table, sol, bool(sol.feasible), assembly.num_parts, int(sol.num_sequences))


def toy_probs(n: int, seed: int):
    """A deterministic 'network': probabilities per (state, part) from a seeded hash."""
    def probs(states):
        out = np.zeros((len(states), n))
        for k, s in enumerate(states):
            out[k] = np.random.default_rng([seed, s]).random(n)
        return out
    return probs


class FunctionScorer:
    """A StepScorer over a fixed probability function ``f(states) -> (B, n)`` (the assembly is not read)."""

    privileged = False

    def __init__(self, f, n: int, default_threshold: float = 0.5) -> None:
        self.f, self.n, self.default_threshold = f, n, default_threshold

    def for_assembly(self, assembly, obs=None) -> _Bound:
        return _Bound(self.f, self.n)


class _Bound:
    def __init__(self, f, n: int) -> None:
        self.f, self.num_parts, self.forward_passes = f, n, 0

    def __call__(self, states):
        self.forward_passes += 1
        return self.f(list(states))


def algorithm1(probs, n: int, lam: float, score: str = "min"):
    """The thesis's TRAVERSE-TREE (recursive DFS over the state tree), placed parts skipped: the reference
    the planner is checked against.

    :return: ``({sequence: score}, set of the states whose probabilities were needed)``.
    """
    out = []
    visited = set()

    def rec(state, seq, ps):
        if state == (1 << n) - 1:
            out.append((tuple(seq), ps))
            return
        visited.add(state)
        y = probs([state])[0]
        for i in range(n):
            if (state >> i) & 1 or y[i] < lam:
                continue
            rec(state | (1 << i), seq + [i], ps + [y[i]])

    rec(0, [], [])
    agg = min if score == "min" else np.prod
    return {s: float(agg(p)) for s, p in out}, visited
