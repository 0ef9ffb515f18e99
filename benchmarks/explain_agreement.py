"""``experts.explain_infeasible`` on natural assemblies: agreement with the exact expert and brute force,
every largest placeable set replayed through the env, every reason checked against the validity table.

For each of ``--num`` natural-mix assemblies (:class:`asp_gym.generator.AssemblyGenerator`, one seeded
Generator) the script builds the validity table (MuJoCo), explains it, and counts:

* *agreement*: the explanation says infeasible exactly when the exact expert
  (:func:`experts.solve_table`) does, and when brute-force replay of all N! orders through the pure core
  finds no complete order (N <= ``--brute-force-max-parts``);
* *largest set*: its size equals the longest valid prefix over all N! orders (brute force), and its order
  replayed through ``gym.make("AssemblySeq-v0")`` is valid at every step and ends in success (feasible)
  or a dead end with exactly the left-over parts remaining (infeasible);
* *reasons*: each left-over part's reason equals :meth:`asp_gym.core.ValidityTable.reason` in that
  state, and the facts it cites hold in the table (no reachable grasp / no placed neighbour / every
  reachable grasp's blocked-by set meets the placed set, and the blocking parts are their union);

plus the mix of kinds per size and the time per explanation (table given). Writes
``benchmarks/results/explain_agreement.{json,md}`` and ``explain_agreement_kinds.png`` (``--quick``:
``explain_agreement_quick.*``; ``--results-dir`` redirects them)::

    MUJOCO_GL=egl .venv/bin/python -m benchmarks.explain_agreement
    MUJOCO_GL=egl .venv/bin/python -m benchmarks.explain_agreement --quick    # smoke test
"""

from __future__ import annotations

import functools
import operator
import statistics
import time
from dataclasses import dataclass

import numpy as np

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/explain_agreement.py: run it from the repository root as "
                     "`python -m benchmarks.explain_agreement`") from None


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``).

    :param num: natural-mix assemblies.
    :param min_parts: smallest assembly.
    :param max_parts: largest assembly.
    :param brute_force_max_parts: largest size also checked by brute force over all N! orders.
    :param robot: robot name.
    :param seed: seed of the assemblies.
    :param results_dir: where the result files go (default benchmarks/results).
    :param quick: tiny budget (smoke test).
    """

    num: int = 500
    min_parts: int = 3
    max_parts: int = 7
    brute_force_max_parts: int = 7
    robot: str = "iiwa7"
    seed: int = 0
    results_dir: str = ""
    quick: bool = False

    def __post_init__(self) -> None:
        if self.quick:
            self.num = 20


def _replay_ok(env, why) -> bool:
    _, info = env.reset(options={"assembly": why.assembly})
    if not why.placed_order:
        return not info["action_mask"].any()
    for i, a in enumerate(why.placed_order):
        if not info["action_mask"][a]:
            return False
        _, _, term, _, info = env.step(a)
        if term != (i == len(why.placed_order) - 1):
            return False
    if info["placed"] != why.placed_order:
        return False
    if why.feasible:
        return bool(info["is_success"])
    return info["failure"] == "dead_end" and info["failure_detail"] == {"remaining": [lo.part for lo in why.left_over]}


def _reason_ok(table, state: int, lo) -> bool:
    from asp_gym.core import FailureReason, parts_from_state

    a = lo.part
    reach = [k for k in range(table.reachable.shape[1]) if table.reachable[a, k]]
    hits = [int(table.blocked_by[a, k]) & state for k in reach]
    if lo.reason != table.reason(state, a)[0]:
        return False
    if tuple(lo.blocking_parts) != parts_from_state(functools.reduce(operator.or_, hits, 0)):
        return False
    if lo.reason == FailureReason.UNREACHABLE:
        return not reach
    if lo.reason == FailureReason.UNSUPPORTED:
        return (not table.first_allowed[a]) if state == 0 else not (int(table.neighbours[a]) & state)
    return lo.reason == FailureReason.BLOCKED and bool(reach) and all(hits)


def run(args: Args) -> dict:
    import gymnasium as gym

    import asp_gym  # noqa: F401  (registers the env)
    import experts
    from asp_gym.generator import AssemblyGenerator
    from asp_gym.sim.checker import PlacementChecker

    # --- seeding: every assembly comes from this one Generator, in a fixed order
    rng = np.random.default_rng(args.seed)
    gen = AssemblyGenerator(min_parts=args.min_parts, max_parts=args.max_parts)
    checker = PlacementChecker(args.robot)
    env = gym.make("AssemblySeq-v0", max_parts=args.max_parts, robot=args.robot)
    counts = {"assemblies": 0, "feasible": 0, "infeasible": 0, "agree_expert": 0, "brute_forced": 0,
              "agree_brute_force": 0, "largest_set_brute_forced": 0, "largest_set_matches": 0,
              "replayed": 0, "replay_ok": 0, "reasons": 0, "reasons_ok": 0}
    kinds: dict[int, dict[str, int]] = {}
    reasons: dict[str, int] = {}
    explain_ms: list[float] = []
    examples: list[str] = []
    warm = gen.generate(args.min_parts, np.random.default_rng(12345))  # imports and first MuJoCo compile
    experts.explain_infeasible(warm, robot=checker.robot, table=checker.table(warm))
    for _ in range(args.num):
        a = gen.sample(rng)
        table = checker.table(a)
        t0 = time.perf_counter()
        why = experts.explain_infeasible(a, robot=checker.robot, table=table)
        explain_ms.append(1e3 * (time.perf_counter() - t0))
        expert = experts.solve_table(table).feasible
        n = a.num_parts
        counts["assemblies"] += 1
        counts["feasible" if why.feasible else "infeasible"] += 1
        counts["agree_expert"] += why.feasible == expert
        if n <= args.brute_force_max_parts:
            complete, longest = experts.brute_force_replay(table)
            counts["brute_forced"] += 1
            counts["agree_brute_force"] += why.feasible == bool(complete)
            counts["largest_set_brute_forced"] += 1
            counts["largest_set_matches"] += len(why.placed_order) == longest
        counts["replayed"] += 1
        counts["replay_ok"] += _replay_ok(env, why)
        for lo in why.left_over:
            counts["reasons"] += 1
            counts["reasons_ok"] += _reason_ok(table, why.placed_state, lo)
            reasons[lo.reason.value] = reasons.get(lo.reason.value, 0) + 1
        k = "feasible" if why.kind is None else why.kind.value
        kinds.setdefault(n, {}).setdefault(k, 0)
        kinds[n][k] += 1
        if why.kind is not None and len(examples) < 5:
            examples.append(why.text)
    env.close()
    return {
        "counts": counts,
        "kinds_by_size": {n: kinds[n] for n in sorted(kinds)},
        "reasons": reasons,
        "explain_ms_median": statistics.median(explain_ms),
        "explain_ms_max": max(explain_ms),
        "examples": examples,
    }


def report(res: dict) -> tuple[str, dict]:
    c = res["counts"]
    checks = [
        ("infeasible exactly when the exact expert says so", c["agree_expert"], c["assemblies"]),
        ("infeasible exactly when brute force over all N! orders finds no complete order", c["agree_brute_force"],
         c["brute_forced"]),
        ("largest placeable set = longest valid prefix over all N! orders", c["largest_set_matches"],
         c["largest_set_brute_forced"]),
        ("its order replayed through `AssemblySeq-v0` (valid steps; success or the dead end of exactly the "
         "left-over parts)", c["replay_ok"], c["replayed"]),
        ("reasons of left-over parts that hold in the validity table", c["reasons_ok"], c["reasons"]),
    ]
    kinds = [[n, *(k.get(kind, 0) for kind in ("feasible", "ordering_conflict", "unreachable_part",
                                                "no_valid_first_part"))] for n, k in res["kinds_by_size"].items()]
    lines = ["# Explanations of infeasibility on natural assemblies", "",
             f"{c['assemblies']} natural-mix assemblies, {c['feasible']} feasible and {c['infeasible']} infeasible.", "",
             C.md_table(["check", "passed", "of"], checks, align="lrr"), "",
             C.md_table(["parts", "feasible", "ordering conflict", "unreachable part", "no valid first part"], kinds,
                        align="r" * 5)]
    reasons = ", ".join(f"{v} {k}" for k, v in sorted(res["reasons"].items()))
    lines += ["", f"Reasons of the left-over parts: {reasons or 'none'}. Explaining takes "
              f"{res['explain_ms_median']:.2f} ms per assembly (median; max {res['explain_ms_max']:.2f} ms) once the "
              "validity table is built.", "", "Examples:", ""]
    lines += [f"* {t}" for t in res["examples"]]
    plt = C.plt()
    fig, ax = plt.subplots(figsize=(6, 3.5), layout="constrained")
    sizes = list(res["kinds_by_size"])
    bottom = np.zeros(len(sizes))
    for kind in ("feasible", "ordering_conflict", "unreachable_part", "no_valid_first_part"):
        v = np.array([res["kinds_by_size"][n].get(kind, 0) for n in sizes], dtype=float)
        if v.any():
            ax.bar([str(n) for n in sizes], v, bottom=bottom, label=kind.replace("_", " "))
            bottom += v
    ax.set_xlabel("parts per assembly")
    ax.set_ylabel("assemblies")
    ax.legend(fontsize=8)
    return "\n".join(lines), {"kinds.png": fig}


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.explain_agreement", Args, argv, __doc__.split("\n\n")[0], run,
                           lambda args, res: report(res))


if __name__ == "__main__":
    main()
