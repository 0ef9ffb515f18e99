"""Transfer small to large on the 3D level with the whole training split: the 3D validity model fitted on every
3-7-part record of ``frames3d-v0`` ``train`` (feasible and infeasible: their tables are as exact), tested on the
feasible 8-12-part records of ``test-large``, one fit per seed.

Planners (head validity, no network): the pairwise terms only, and the set-dependent terms GIVEN the stability
rule from the geometry and the hold budget (:class:`agents.validity_model3d.ValidityModel3D`, one fit composed
both ways). With ``--learned-stability`` the fit also learns the stability rule
(:mod:`agents.stability_model3d`, ``set_terms="learned"``) and a third planner composes with it; the result files
are then ``transfer_frames3d_learned``. Top-1 sequence (``max_sequences=1``, ``--plan-seconds`` per plan)
replayed through ``AssemblySeq3D-v0`` reset on the record with its stored table; failed replays counted by the
env's failure reason. The networks' transfer (trained on 600 assemblies) is in ``sequence_prediction_frames3d.md``.

Writes ``benchmarks/results/transfer_frames3d.{json,md}``; the seed jobs are cached under ``--out``. Reproduce::

    MUJOCO_GL=egl .venv/bin/python -m benchmarks.transfer_frames3d
    MUJOCO_GL=egl .venv/bin/python -m benchmarks.transfer_frames3d --learned-stability --name learned
    MUJOCO_GL=egl .venv/bin/python -m benchmarks.transfer_frames3d --quick    # smoke test
"""

from __future__ import annotations

import time
from dataclasses import dataclass

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/transfer_frames3d.py: run it from the repository root as "
                     "`python -m benchmarks.transfer_frames3d`") from None
from benchmarks import sequence_prediction_frames3d as SP
from benchmarks import sequence_prediction_frames3d_report as R

CACHE_VERSION = 1
PLANNERS = ("pairwise", "setdep", "setdep_learned")


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``)."""

    suite: str = "frames3d-v0"
    max_train: int = 0
    """training records used (0: all 3-7-part records of the train split)"""
    transfer_split: str = "test-large"
    seeds: int = 3
    validity_min_steps: int = 4000
    plan_seconds: float = 3.0
    """time budget of one plan [s]"""
    learned_stability: bool = False
    """also learn the stability rule (jobs learned_seed<i>) and plan with it beside the other two compositions"""
    name: str = ""
    """suffix of the result files' name (transfer_frames3d_<name>)"""
    threads: int = 1
    out: str = "runs/transfer_frames3d"
    only: str = ""
    """comma list of jobs (seed0, ...) this process computes"""
    report_only: bool = False
    results_dir: str = ""
    """where the result files go (default benchmarks/results)"""
    quick: bool = False
    """tiny budget (smoke test)"""
    progress: bool = False

    def __post_init__(self) -> None:
        if self.quick:
            self.max_train, self.seeds, self.validity_min_steps, self.plan_seconds = 24, 1, 20, 5.0


def _seed(args: Args, seed: int, train: list, test: list) -> dict:
    import gymnasium as gym

    import agents
    import asp_gym  # noqa: F401  (registers the envs)
    from agents.validity_model3d import ValidityModel3DConfig, fit_validity_model3d

    t0 = time.perf_counter()
    terms = "learned" if args.learned_stability else "rule"
    vm = fit_validity_model3d(train, ValidityModel3DConfig(min_steps=args.validity_min_steps, set_terms=terms),
                              seed=seed, num_threads=args.threads, progress=args.progress)
    print(f"seed {seed}: fitted in {time.perf_counter() - t0:.0f} s", flush=True)
    env = gym.make("AssemblySeq3D-v0", max_parts=24)
    out = {"seed": seed, "validity": {k: v for k, v in vm.train_info.items() if k != "history"}, "transfer": {}}
    compositions = (("pairwise", "none"), ("setdep", "rule"))
    if args.learned_stability:
        compositions += (("setdep_learned", "learned"),)
    for pid, terms in compositions:
        pol = SP._ScorerPlanner(agents.ValidityScorer(vm.with_set_terms(terms)))
        out["transfer"][pid] = SP._evaluate(pol, test, env, all_sequences=False, plan_seconds=args.plan_seconds)
    return out


def run(args: Args) -> dict:
    import experts

    C.setup(args.threads)
    train = [r for r in experts.load_suite(args.suite, "train") if 3 <= r.num_parts <= 7]
    train = train[:args.max_train] if args.max_train else train
    test = [r for r in experts.load_suite(args.suite, args.transfer_split) if r.feasible]
    test = test[:6] if args.quick else test
    out = {"train_records": len(train), "train_feasible": sum(r.feasible for r in train), "test_records": len(test),
           "seeds": []}
    for s in range(args.seeds):
        key = {"version": CACHE_VERSION, "seed": s, "args": {k: getattr(args, k) for k in (
            "suite", "max_train", "transfer_split", "validity_min_steps", "plan_seconds", "quick")}}
        if args.learned_stability:  # the default jobs' keys stay as they were
            key["learned_stability"] = True
        res = C.cached_job(args, f"{'learned_seed' if args.learned_stability else 'seed'}{s}", key, lambda s=s: _seed(args, s, train, test))
        if res is not None:
            out["seeds"].append(res)
    return out


def report(args: Args, res: dict):
    if not res["seeds"]:
        print("no seed result stored or computed: nothing to report")
        return None
    agg = R.aggregate({"folds": [{"cv": {}, "transfer": s["transfer"]} for s in res["seeds"]]})["transfer"]
    res["aggregate"] = agg
    res["given"] = {p: R.GIVEN[p] for p in PLANNERS if p in agg}
    sizes = sorted({n for a in agg.values() for n in a["by_size"]})
    lines = [
        "# Transfer on the 3D level: the validity model fitted on the whole training split", "",
        f"Fitted on {res['train_records']} records of 3-7 parts of `{args.suite}` `train` ({res['train_feasible']} "
        f"feasible; every record's table counts), at least {args.validity_min_steps} optimiser steps, one fit per "
        f"seed ({len(res['seeds'])} seeds: 0..{len(res['seeds']) - 1}); tested on the {res['test_records']} feasible "
        f"records of `{args.transfer_split}` (8-12 parts). Top-1 sequence (`max_sequences=1`, at most "
        f"{args.plan_seconds:g} s per plan) replayed through `AssemblySeq3D-v0`. Pooled rate with Wilson 95% "
        "interval; mean over the seeds with Student t 95% interval.", "",
        C.md_table(["planner", "top-1 replay, pooled [95% CI]", "per seed", "mean [t 95%]", "failed replays by reason",
                    "plan ms (median)"],
                   [[R.LABELS[p], R._ci(a["replay"]), ", ".join(f"{x:.3f}" for x in a["per_seed"]),
                     R._t(a["t95"][0], a["t95"]) if a["t95"] else "-", R._failures(a["failures"]),
                     f"{a['plan_ms_median']:.0f}"] for p, a in agg.items()], align="lrrrlr"), "",
        C.md_table(["planner", *[f"{n} parts" for n in sizes]],
                   [[R.LABELS[p], *[f"{a['by_size'][n]['rate']:.3f} ({a['by_size'][n]['trials']})"
                                    if n in a["by_size"] else "-" for n in sizes]] for p, a in agg.items()],
                   align="l" + "r" * len(sizes)), "",
        "What each planner is given:", "",
        *[f"* **{R.LABELS[p]}**: {R.GIVEN[p]}." for p in agg],
    ]
    for s in res["seeds"]:
        for part in s["transfer"].values():
            part.pop("rows", None)  # per-assembly rows stay in the job cache
    return "\n".join(lines), None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.transfer_frames3d", Args, argv, __doc__.split("\n\n")[0], run, report)


if __name__ == "__main__":
    main()
