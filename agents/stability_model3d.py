"""A learned stability rule for the 3D level: which placed parts must be held, as a function of the placed set.

Not in the thesis. The level's analytic rule (:mod:`asp_gym.stability`) judges rigid clusters by their centre of
mass over the hull of their support patches, with the loads resting on them. This module learns the rule's
output from the tables of a dataset instead of computing it: a two-round message-passing network over the
placed parts predicts, for every placed part ``i`` of a state ``S``, the probability that ``i`` is held::

    m1_i = sum_{j in S, j != i} phi1([x_i, e_ij])            h1_i = rho1([x_i, m1_i])
    m2_i = sum_{j in S, j != i} phi2([h1_i, h1_j, e_ij])     p_held(i | S) = sigmoid(rho2([h1_i, m2_i]))

Inputs, geometry only (millimetres scaled to decimetres): per part ``x_i`` (14) its centre of mass, extents,
mass, bracket flag, whether it rests on the table, and its table patch (area, centroid offset from the centre of
mass, half-sizes); per pair ``e_ij`` (22) the other part's offset, extents, mass and bracket flag, whether the two
are bolted (a bracket touches the other) or touch, and the support patch of ``i`` on ``j`` and of ``j`` on ``i``
(presence, area, centroid offset, half-sizes).

What it is GIVEN (documented constraints of the level, not learned): rigid clusters are the components of the
bolted graph (a bracket bolts what it touches: geometry), a cluster is held when the mean of its members'
``p_held`` is at least 0.5, and a held cluster's holder grips its heaviest member off the table (the level's
holder rule). No simulator runs at planning time.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor, nn

from asp_gym.parts import PartType

__all__ = ["StabilityNet", "stability_inputs", "LearnedHoldState", "fit_stability_net", "PART_DIM", "PAIR_DIM"]

PART_DIM = 14
"""Per-part inputs (module docstring)."""
PAIR_DIM = 22
"""Per part-pair inputs (module docstring)."""
_DM = 100.0  # mm per decimetre


def _patch(rects, com_xy: np.ndarray) -> np.ndarray:
    """(6,) presence, area [dm^2], centroid offset from ``com_xy`` [dm], half-sizes [dm] of the union box."""
    if not rects:
        return np.zeros(6)
    r = np.asarray(rects, dtype=float).reshape(-1, 4)
    area = float(((r[:, 1] - r[:, 0]) * (r[:, 3] - r[:, 2])).sum()) / _DM ** 2
    x0, x1, y0, y1 = r[:, 0].min(), r[:, 1].max(), r[:, 2].min(), r[:, 3].max()
    return np.array([1.0, area, ((x0 + x1) / 2 - com_xy[0]) / _DM, ((y0 + y1) / 2 - com_xy[1]) / _DM,
                     (x1 - x0) / 2 / _DM, (y1 - y0) / 2 / _DM])


def stability_inputs(assembly) -> tuple[Tensor, Tensor, tuple[int, ...], tuple[tuple[bool, float], ...]]:
    """``(x (N, PART_DIM), e (N, N, PAIR_DIM), bolted (N,) bitmasks, grip keys (N,))`` of an
    :class:`~asp_gym.assembly3d.Assembly3D` (the grip key orders a cluster's members for its holder: off the
    table first, then the heaviest)."""
    parts = assembly.parts
    n = len(parts)
    com = np.array([np.asarray(p.com_mm, float) for p in parts]).reshape(n, 3)
    ext = np.array([np.asarray(p.extents_mm, float) for p in parts]).reshape(n, 3)
    mass = np.array([float(p.mass_kg) for p in parts])
    bracket = np.array([p.type == PartType.ANGLE_BRACKET for p in parts], dtype=bool)
    on_table = np.asarray(assembly.on_table, dtype=bool)
    touch = np.asarray(assembly.touching, dtype=bool) & ~np.eye(n, dtype=bool)
    bolted = touch & (bracket[:, None] | bracket[None, :])
    patches = [assembly.contact_patches(i) for i in range(n)]
    x = np.zeros((n, PART_DIM))
    e = np.zeros((n, n, PAIR_DIM))
    for i in range(n):
        x[i] = np.concatenate([com[i] / _DM, ext[i] / _DM, [mass[i] * 10.0, bracket[i], on_table[i]],
                               _patch(patches[i].get(-1, []), com[i])[1:]])
        for j in range(n):
            if j != i:
                e[i, j] = np.concatenate([(com[j] - com[i]) / _DM, ext[j] / _DM, [mass[j] * 10.0, bracket[j],
                                          bolted[i, j], touch[i, j]], _patch(patches[i].get(j, []), com[i]),
                                          _patch(patches[j].get(i, []), com[i])])
    masks = tuple(int(sum(1 << j for j in np.flatnonzero(bolted[i]))) for i in range(n))
    grip = tuple((not bool(on_table[i]), float(mass[i])) for i in range(n))
    return torch.tensor(x, dtype=torch.float32), torch.tensor(e, dtype=torch.float32), masks, grip


def _mlp(cin: int, hidden: int, cout: int, layers: int = 2) -> nn.Sequential:
    mods: list[nn.Module] = []
    for k in range(layers):
        mods += [nn.Linear(cin if k == 0 else hidden, hidden), nn.SiLU()]
    mods.append(nn.Linear(hidden, cout))
    return nn.Sequential(*mods)


def state_bits(states: np.ndarray, n: int) -> Tensor:
    """(B, N) float32 placed flags of int64 bitmask states."""
    return torch.from_numpy(((np.asarray(states, dtype=np.int64)[:, None] >> np.arange(n)) & 1).astype(np.float32))


class StabilityNet(nn.Module):
    """The two-round message-passing network of the module docstring.

    :param hidden: width of every MLP (two hidden layers each).

    ``forward(x (N, PART_DIM), e (N, N, PAIR_DIM), bits (B, N)) -> (B, N)`` logits of ``p_held`` (meaningful for
    the placed parts of each state).
    """

    def __init__(self, hidden: int = 64) -> None:
        super().__init__()
        self.phi1 = _mlp(PART_DIM + PAIR_DIM, hidden, hidden)
        self.rho1 = _mlp(PART_DIM + hidden, hidden, hidden)
        self.phi2 = _mlp(2 * hidden + PAIR_DIM, hidden, hidden)
        self.rho2 = _mlp(2 * hidden, hidden, 1)

    def forward(self, x: Tensor, e: Tensor, bits: Tensor) -> Tensor:
        n, b = x.shape[0], bits.shape[0]
        off = (1.0 - torch.eye(n)).unsqueeze(-1)
        m1 = torch.einsum("bj,ijh->bih", bits, self.phi1(torch.cat([x.unsqueeze(1).expand(n, n, -1), e], -1)) * off)
        h1 = self.rho1(torch.cat([x.unsqueeze(0).expand(b, -1, -1), m1], -1))
        pair = torch.cat([h1.unsqueeze(2).expand(b, n, n, -1), h1.unsqueeze(1).expand(b, n, n, -1),
                          e.unsqueeze(0).expand(b, -1, -1, -1)], -1)
        m2 = torch.einsum("bj,bijh->bih", bits, self.phi2(pair) * off.unsqueeze(0))
        return self.rho2(torch.cat([h1, m2], -1)).squeeze(-1)


def _clusters(state: int, bolted: Sequence[int]) -> list[int]:
    out, rest = [], state
    while rest:
        comp = frontier = rest & -rest
        while frontier:
            bit = frontier & -frontier
            frontier ^= bit
            new = bolted[bit.bit_length() - 1] & state & ~comp
            comp |= new
            frontier |= new
        out.append(comp)
        rest &= ~comp
    return out


class LearnedHoldState:
    """The learned rule on one assembly: :meth:`holder_parts` and :meth:`num_held` of a state, like
    :class:`asp_gym.stability.StabilityFacts` (memoised per state).

    :param net: a fitted :class:`StabilityNet`; :param assembly: the assembly.
    """

    def __init__(self, net: StabilityNet, assembly) -> None:
        self.x, self.e, self.bolted, self.grip = stability_inputs(assembly)
        self.net, self.n = net, assembly.num_parts
        self._cache: dict[int, tuple[int, int, int]] = {}

    def prefetch(self, states: Sequence[int]) -> None:
        """Evaluate the network on many states at once (the planner's batches)."""
        todo = sorted({int(s) for s in states if int(s) and int(s) not in self._cache})
        if not todo:
            return
        with torch.no_grad():
            p = torch.sigmoid(self.net(self.x, self.e, state_bits(np.array(todo), self.n))).numpy()
        for s, row in zip(todo, p, strict=True):
            held = holders = num = 0
            for c in _clusters(s, self.bolted):
                members = [i for i in range(self.n) if (c >> i) & 1]
                if float(np.mean(row[members])) >= 0.5:
                    held, num = held | c, num + 1
                    holders |= 1 << max(members, key=lambda i: (*self.grip[i], -i))
            self._cache[s] = (held, holders, num)

    def _state(self, state: int) -> tuple[int, int, int]:
        state = int(state)
        if not state:
            return 0, 0, 0
        if state not in self._cache:
            self.prefetch([state])
        return self._cache[state]

    def held_parts(self, state: int) -> int:
        return self._state(state)[0]

    def holder_parts(self, state: int) -> int:
        return self._state(state)[1]

    def num_held(self, state: int) -> int:
        return self._state(state)[2]


def fit_stability_net(records: Sequence, hidden: int = 64, epochs: int = 10, lr: float = 2e-3, seed: int = 0,
                      progress: bool = False) -> tuple[StabilityNet, list[float]]:
    """Fit a :class:`StabilityNet` to the held parts of every state of each record's table
    (``table.stability.held_parts``); one optimiser step per assembly (all its states), Adam with a one-cycle
    schedule, order seeded by ``seed`` (weights are initialised under the caller's torch RNG).

    :return: the network in eval mode and the mean loss per epoch.
    """
    from tqdm.auto import tqdm

    net = StabilityNet(hidden)
    data = []
    for rec in records:
        table = getattr(rec, "table", None) or rec.solution.table
        n = rec.num_parts
        states = np.arange(1, 1 << n, dtype=np.int64)
        held = np.array([table.stability.held_parts(int(s)) for s in states], dtype=np.int64)
        x, e, _, _ = stability_inputs(rec.assembly)
        data.append((x, e, state_bits(states, n), state_bits(held, n)))
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=max(1, epochs * len(data)))
    rng = np.random.default_rng(seed)
    lossf = nn.BCEWithLogitsLoss()
    history = []
    net.train()
    for _ in tqdm(range(epochs), desc="fit_stability_net", leave=False, disable=not progress):
        total = 0.0
        for k in rng.permutation(len(data)):
            x, e, bits, y = data[k]
            placed = bits > 0
            loss = lossf(net(x, e, bits)[placed], y[placed])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach())
        history.append(total / max(1, len(data)))
    return net.eval(), history
