"""Hand-built stability facts and frames3d validity tables with known answers, and random small ones.

Coordinates in mm; masses in kg (profiles 0.35 kg/m, brackets 0.02 kg, as the data model's).
"""

from __future__ import annotations

import numpy as np

from asp_gym.core3d import FramesValidityTable
from asp_gym.stability import StabilityFacts

TABLE = -1


def make_facts(mass, com_xy, brackets=(), touching=(), patches=None, eps_mm=0.5) -> StabilityFacts:
    """Facts of N parts: ``com_xy`` per part (z = 0), ``touching`` pairs, ``patches`` {(i, j): rect or
    [rects]} with ``j = TABLE`` for the table."""
    n = len(mass)
    is_bracket = np.zeros(n, dtype=bool)
    is_bracket[list(brackets)] = True
    joins = np.zeros(n, dtype=np.int64)
    for i, j in touching:
        if is_bracket[i] or is_bracket[j]:
            joins[i] |= 1 << j
            joins[j] |= 1 << i
    rects = {k: ([v] if np.ndim(v) == 1 else list(v)) for k, v in (patches or {}).items()}
    r = max((len(v) for v in rects.values()), default=1)
    arr = np.full((n, n + 1, r, 4), np.nan)
    for (i, j), seq in rects.items():
        arr[i, n if j == TABLE else j, :len(seq)] = seq
    com = np.column_stack([np.asarray(com_xy, dtype=float).reshape(n, 2), np.zeros(n)])
    return StabilityFacts(np.asarray(mass, dtype=float), com, is_bracket, joins, arr, eps_mm)


def make_table(facts, reachable, blocked, neighbours, grounded, holder_blocked=None, hold_budget=1):
    reachable = np.array(reachable, dtype=bool)
    hb = np.zeros(reachable.shape, dtype=np.int64) if holder_blocked is None else np.array(holder_blocked)
    return FramesValidityTable(reachable, np.array(blocked, dtype=np.int64), hb.astype(np.int64),
                               np.array(neighbours, dtype=np.int64), np.array(grounded, dtype=bool),
                               facts, hold_budget)


def neighbour_masks(n, touching):
    out = [0] * n
    for i, j in touching:
        out[i] |= 1 << j
        out[j] |= 1 << i
    return out


def bridge() -> FramesValidityTable:
    """Posts 0 (x 0-20) and 1 (x 120-140), 120 mm tall; beam 2 between their sides (x 20-120, z 80-100)
    with nothing under it; brackets 3 and 4 on the beam's top in the corners with the posts (x 20-40 and
    100-120), bolting beam and post. The beam's one variant descends where the brackets sit (blocked by 3
    and 4), so it goes in before them, alone: held. Infeasible with hold budget 0, feasible with 1."""
    touching = [(0, 2), (1, 2), (0, 3), (2, 3), (1, 4), (2, 4)]
    post, beam = 0.35 * 0.12, 0.35 * 0.1
    facts = make_facts(
        [post, post, beam, 0.02, 0.02], [(10, 10), (130, 10), (70, 10), (30, 10), (110, 10)],
        brackets=(3, 4), touching=touching,
        patches={(0, TABLE): (0, 20, 0, 20), (1, TABLE): (120, 140, 0, 20),
                 (3, 2): (20, 40, 0, 20), (4, 2): (100, 120, 0, 20)})
    return make_table(facts, reachable=[[True]] * 5, blocked=[[0], [0], [0b11000], [0], [0]],
                      neighbours=neighbour_masks(5, touching), grounded=[True, True, False, False, False])


def cantilever() -> FramesValidityTable:
    """Post 0 (x 0-20) and a 100 mm profile 1 lying on its top from x 0 to 100 (centre of mass at x 50,
    over nothing): held after every order, so the last placement is unstable."""
    facts = make_facts([0.035, 0.035], [(10, 10), (50, 10)],
                       patches={(0, TABLE): (0, 20, 0, 20), (1, 0): (0, 20, 0, 20)})
    return make_table(facts, [[True], [True]], [[0], [0]], [0b10, 0b01], [True, False])


def two_cantilevers() -> FramesValidityTable:
    """Two posts 0 and 1 far apart, each with an off-centre profile on top (2 on 0, 3 on 1), and a far
    grounded profile 4 whose only variant passes through the holder of part 2."""
    facts = make_facts([0.035] * 5, [(10, 10), (210, 10), (50, 10), (250, 10), (500, 10)],
                       patches={(0, TABLE): (0, 20, 0, 20), (1, TABLE): (200, 220, 0, 20),
                                (2, 0): (0, 20, 0, 20), (3, 1): (200, 220, 0, 20),
                                (4, TABLE): (450, 550, 0, 20)})
    return make_table(facts, [[True]] * 5, [[0]] * 5, [0b100, 0b1000, 0b1, 0b10, 0],
                      [True, True, False, False, True], holder_blocked=[[0], [0], [0], [0], [0b100]])


def random_table(rng: np.random.Generator, n: int, k: int = 2, hold_budget: int = 1) -> FramesValidityTable:
    """A random small table: integer patches on a 0-40 mm grid, random brackets, sparse blockers and holders
    (about a quarter of them feasible with hold budget 1)."""
    touching = [(i, j) for i in range(n) for j in range(i + 1, n) if rng.random() < 0.5]
    brackets = tuple(i for i in range(n) if rng.random() < 0.25)
    patches = {}
    for i in range(n):
        for j in [TABLE, *range(n)]:
            if j != i and rng.random() < (0.8 if j == TABLE else 0.4):
                x0, y0 = rng.integers(0, 15, size=2)
                x1, y1 = x0 + rng.integers(10, 30), y0 + rng.integers(10, 30)
                patches[(i, j)] = (float(x0), float(x1), float(y0), float(y1))
    facts = make_facts(rng.uniform(0.01, 0.05, n), rng.integers(8, 32, (n, 2)), brackets, touching, patches)

    def sparse() -> np.ndarray:
        bits = rng.random((n, k, n)) < 0.15
        return (bits * (1 << np.arange(n))).sum(axis=2).astype(np.int64)

    return make_table(facts, rng.random((n, k)) < 0.85, sparse(), neighbour_masks(n, touching),
                      rng.random(n) < 0.7, holder_blocked=sparse(), hold_budget=hold_budget)


def free_table(assembly, hold_budget: int = 1) -> FramesValidityTable:
    """The table of a real Assembly3D whose every part has one variant that nothing blocks: only support
    and stability decide."""
    from asp_gym.core import support_facts
    from asp_gym.parts import PartType
    from asp_gym.stability import stability_facts

    n = assembly.num_parts
    neighbours, _ = support_facts(assembly)
    grounded = assembly.on_table & (assembly.part_types != int(PartType.ANGLE_BRACKET))
    return make_table(stability_facts(assembly), [[True]] * n, [[0]] * n, neighbours, grounded,
                      hold_budget=hold_budget)
