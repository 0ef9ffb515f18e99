"""How hard the 3D level is, per size: infeasible share by kind, masked-random success, feasible-order counts.

For natural assemblies of ``AssemblySeq3D-v0`` (:class:`asp_gym.generator3d.FrameGenerator`, sizes 3..15), with
the validity tables of :class:`asp_gym.sim.checker3d.FramesChecker` and the exact expert:

* the share of infeasible assemblies, by kind (:func:`experts.explain_infeasible`: unstable, over the hold
  budget, holder blocks, unreachable part, no valid first part, ordering conflict);
* the masked-random policy's success probability on feasible assemblies, computed exactly over the state tree
  (each valid action equally likely: ``P(S) = mean over valid a of P(S | a)``), and its mean per size;
* the distribution of the number of feasible orders (min, median, 90th percentile, max) of feasible assemblies;
* the same for the flat level's natural mix at the same sizes, as a reference.

Writes ``benchmarks/results/frames3d_difficulty.{json,md}``.

Reproduce::

    MUJOCO_GL=egl .venv/bin/python -m benchmarks.frames3d_difficulty            # full run
    MUJOCO_GL=egl .venv/bin/python -m benchmarks.frames3d_difficulty --quick    # smoke test
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/frames3d_difficulty.py: run it from the repository root as "
                     "`python -m benchmarks.frames3d_difficulty`") from None


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``)."""

    sizes: tuple[int, ...] = tuple(range(3, 16))
    """assembly sizes"""
    per_size: int = 60
    """assemblies per size and level"""
    hold_budget: int = 1
    """the 3D level's holding budget"""
    robot: str = "iiwa7"
    seed: int = 0
    results_dir: str = ""
    """where the result files go (default benchmarks/results)"""
    quick: bool = False
    """tiny budget (smoke test)"""

    def __post_init__(self) -> None:
        if self.quick:
            self.sizes, self.per_size = (3, 6), 3


def masked_random_success(table) -> float:
    """Exact probability that choosing uniformly among the valid actions completes the assembly."""
    full = (1 << table.num_parts) - 1
    memo: dict[int, float] = {full: 1.0}

    def p(state: int) -> float:
        hit = memo.get(state)
        if hit is not None:
            return hit
        valid = table.valid_actions(state)
        acts = [a for a in range(table.num_parts) if (valid >> a) & 1]
        v = sum(p(state | (1 << a)) for a in acts) / len(acts) if acts else 0.0
        memo[state] = v
        return v

    return p(0)


def _size_stats(level: str, args: Args, n: int) -> dict:
    import experts
    from benchmarks._levels import natural_tables

    kinds: Counter[str] = Counter()
    random_success, orders = [], []
    for assembly, table in natural_tables(level, n, args.per_size, args.seed, args.robot, args.hold_budget):
        sol = experts.solve_table(table)
        if sol.feasible:
            random_success.append(masked_random_success(table))
            orders.append(int(sol.num_sequences))
        else:
            kinds[str(experts.explain_infeasible(assembly, robot=args.robot, table=table, solution=sol).kind)] += 1
    total = args.per_size
    q = (lambda v, f: float(np.quantile(np.array(v, dtype=float), f))) if orders else (lambda v, f: None)
    return {
        "assemblies": total,
        "infeasible_share": 1.0 - len(orders) / total,
        "infeasible_by_kind": {k: c / total for k, c in sorted(kinds.items())},
        "masked_random_success": float(np.mean(random_success)) if random_success else None,
        "orders": {"min": min(orders, default=None), "median": q(orders, 0.5), "p90": q(orders, 0.9),
                   "max": max(orders, default=None)},
    }


def run(args: Args) -> dict:
    out: dict[str, dict] = {"frames3d": {}, "flat": {}}
    for level in ("frames3d", "flat"):
        for n in args.sizes:
            out[level][str(n)] = s = _size_stats(level, args, n)
            print(f"[frames3d_difficulty] {level} {n} parts: infeasible {s['infeasible_share']:.2f} "
                  f"{s['infeasible_by_kind']}, masked random {s['masked_random_success']}", flush=True)
    return out


def _fmt_orders(o: dict) -> str:
    if o["min"] is None:
        return "-"
    return f"{o['min']:,} / {o['median']:,.0f} / {o['p90']:,.0f} / {o['max']:,}"


def report(args: Args, res: dict):
    kinds = sorted({k for s in res["frames3d"].values() for k in s["infeasible_by_kind"]})
    rows = []
    for n in args.sizes:
        s, f = res["frames3d"][str(n)], res["flat"][str(n)]
        rows.append([n, f"{100 * s['infeasible_share']:.0f}%",
                     *[f"{100 * s['infeasible_by_kind'].get(k, 0.0):.0f}%" for k in kinds],
                     C.fmt(s["masked_random_success"]), _fmt_orders(s["orders"]),
                     f"{100 * f['infeasible_share']:.0f}%", C.fmt(f["masked_random_success"]),
                     _fmt_orders(f["orders"])])
    lines = [
        "# Difficulty of the 3D level (`AssemblySeq3D-v0`) per size",
        "",
        f"Natural assemblies, {args.per_size} per size and level, seed {args.seed}, robot {args.robot}, "
        f"3D hold budget {args.hold_budget}. Masked-random success is the exact probability over the state "
        "tree, averaged over feasible assemblies; orders are the number of feasible orders "
        "(min / median / p90 / max) of feasible assemblies. The flat level's natural mix is the reference.",
        "",
        C.md_table(["parts", "3D infeasible", *[f"3D {k}" for k in kinds], "3D masked random",
                    "3D orders", "flat infeasible", "flat masked random", "flat orders"], rows,
                   align="r" * (7 + len(kinds))),
    ]
    return "\n".join(lines), None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.frames3d_difficulty", Args, argv, __doc__.split("\n\n")[0], run, report)


if __name__ == "__main__":
    main()
