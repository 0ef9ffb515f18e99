"""The pairwise gap per level and per size: how much of validity a pairwise model cannot compose.

For natural assemblies of each level (the flat level's :class:`asp_gym.generator.AssemblyGenerator`, the 3D
level's :class:`asp_gym.generator3d.FrameGenerator`) and each size, the share of reachable (state, action) pairs
whose validity differs from what the facts observed on states of at most two parts compose to
(:func:`experts.pairwise.pairwise_gap`, definition in :mod:`experts.pairwise`). On ``AssemblySeq-v0`` the
composition is the rule itself, so the gap is 0; on ``AssemblySeq3D-v0`` stability, the holding budget and the
holders read the whole placed set.

Writes ``benchmarks/results/pairwise_gap.{json,md}``: ``{"flat": {"7": 0.0, ...}, "frames3d": {"7": ...}}``
plus the counts behind each figure under ``"detail"``.

Reproduce::

    MUJOCO_GL=egl .venv/bin/python -m benchmarks.pairwise_gap            # full run
    MUJOCO_GL=egl .venv/bin/python -m benchmarks.pairwise_gap --quick    # smoke test
"""

from __future__ import annotations

import time
from dataclasses import dataclass

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/pairwise_gap.py: run it from the repository root as "
                     "`python -m benchmarks.pairwise_gap`") from None


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``)."""

    sizes: tuple[int, ...] = tuple(range(3, 13))
    """assembly sizes (both levels)"""
    per_size: int = 40
    """assemblies per level and size"""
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
            self.sizes, self.per_size = (3, 5), 2


def run(args: Args) -> dict:
    from benchmarks._levels import natural_tables
    from experts.pairwise import pairwise_gap

    gaps: dict[str, dict[str, float]] = {}
    detail: dict[str, dict[str, dict]] = {}
    for level in ("flat", "frames3d"):
        gaps[level], detail[level] = {}, {}
        for n in args.sizes:
            t0 = time.perf_counter()
            pairs = differ = false_valid = 0
            per_assembly = []
            for _, table in natural_tables(level, n, args.per_size, args.seed, args.robot, args.hold_budget):
                g = pairwise_gap(table)
                pairs, differ, false_valid = pairs + g.pairs, differ + g.differ, false_valid + g.false_valid
                per_assembly.append(g.gap)
            gaps[level][str(n)] = differ / pairs if pairs else 0.0
            detail[level][str(n)] = {"assemblies": args.per_size, "pairs": pairs, "differ": differ,
                                     "false_valid": false_valid,
                                     "assemblies_with_gap": int(sum(g > 0 for g in per_assembly)),
                                     "seconds": time.perf_counter() - t0}
            print(f"[pairwise_gap] {level} {n} parts: gap {gaps[level][str(n)]:.4f} "
                  f"({differ}/{pairs} pairs)", flush=True)
    return {**gaps, "detail": detail}


def report(args: Args, res: dict):
    rows = []
    for n in args.sizes:
        row = [n]
        for level in ("flat", "frames3d"):
            d = res["detail"][level][str(n)]
            row += [f"{100 * res[level][str(n)]:.2f}%", f"{d['differ']:,} / {d['pairs']:,}",
                    f"{d['assemblies_with_gap']} / {d['assemblies']}"]
        rows.append(row)
    lines = [
        "# Pairwise gap per level and size",
        "",
        "Share of reachable (state, action) pairs whose validity differs from the composition of the facts "
        "observed on states of at most two parts (`experts.pairwise`). Natural assemblies of each level, "
        f"{args.per_size} per size, seed {args.seed}, robot {args.robot}, 3D hold budget {args.hold_budget}.",
        "",
        C.md_table(["parts", "flat gap", "flat pairs differing", "flat assemblies with a gap", "frames3d gap",
                    "frames3d pairs differing", "frames3d assemblies with a gap"], rows, align="r" * 7),
        "",
        "The flat gap is 0 by construction: the flat rule composes pairwise facts exactly "
        "(`asp_gym/core.py`). The 3D level's stability, holding budget and holders read the whole placed set.",
    ]
    return "\n".join(lines), None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.pairwise_gap", Args, argv, __doc__.split("\n\n")[0], run, report)


if __name__ == "__main__":
    main()
