"""Feasibility on the 3D level for the rare infeasibility kinds (issue 21): the ROC AUC of the scorer
:mod:`benchmarks.feasibility_frames3d` selects on ``val`` for the kinds ``test-infeasible`` holds too few of.

The suite's ``test-infeasible`` split follows the natural mix, where a part out of the arm's reach and a frame
that needs two held parts at once are rare (one frame each in its 250 infeasible ones). This script draws more
of each from a development seed (``--seed``, outside the suites' reserved range), labels every draw with the
exact expert (MuJoCo tables, :func:`experts.explain_infeasible`) and keeps the draws of the kind until
``--per-kind`` are found (at most ``--max-draws`` draws):

* ``over_hold_budget``: natural 3-7-part frames (:class:`asp_gym.generator3d.FrameGenerator` defaults);
* ``unreachable_part``: 3-7-part frames whose part centres lie ``--far-reach-mm`` from the base, beyond the
  natural ``reach_mm`` (400, 800) mm: out of the training distribution by construction.

The scorer is refitted as ``feasibility_frames3d`` fits it (the same seeded ``--max-train`` feasible ``train``
records, threshold from ``val`` by the quantile rule, seed 0) and scores the kept frames against the 250 feasible
frames of ``test-infeasible`` (each kind's frames against all of them), with 95% stratified bootstrap intervals;
the share of each kind the ``val`` threshold rejects comes with a Wilson interval. The scorer is given what
``feasibility_frames3d.md`` says it is given; no simulator at score time.

Writes ``benchmarks/results/feasibility_frames3d_kinds.{json,md}``; the draws and the scorer are cached under
``--out``. Reproduce::

    MUJOCO_GL=egl .venv/bin/python -m benchmarks.feasibility_frames3d_kinds
    MUJOCO_GL=egl .venv/bin/python -m benchmarks.feasibility_frames3d_kinds --quick    # smoke test
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/feasibility_frames3d_kinds.py: run it from the repository root as "
                     "`python -m benchmarks.feasibility_frames3d_kinds`") from None
from benchmarks import feasibility_frames3d as F
from benchmarks.model_cache import cached_file

CACHE_VERSION = 1
KINDS = ("over_hold_budget", "unreachable_part")
"""The rare kinds drawn, in report order."""


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``)."""

    suite: str = "frames3d-v0"
    scorer: str = field(default="validity", metadata={"help": "the scorer feasibility_frames3d selected on val"})
    per_kind: int = field(default=40, metadata={"help": "frames of each rare kind to find"})
    max_draws: int = field(default=8000, metadata={"help": "labelled draws per kind at most"})
    far_reach_mm: tuple[float, ...] = field(default=(650.0, 950.0), metadata={
        "help": "(min, max) xy distance of the part centres of the unreachable_part draws [mm]"})
    max_train: int = field(default=2000, metadata={"help": "feasible train records the scorer learns from"})
    keep_rate: float = field(default=0.99, metadata={"help": "quantile rule: share of feasible val kept"})
    validity_min_steps: int | None = field(default=None, metadata={"help": "smoke tests only"})
    bootstrap: int = 1000
    seed: int = field(default=31, metadata={"help": "seed of the draws (a development seed)"})
    threads: int | None = 1
    out: str = field(default="runs/feasibility_frames3d_kinds", metadata={"help": "draws and the fitted scorer"})
    only: str = field(default="", metadata={"help": "comma list of jobs (draw_<kind>) this process computes"})
    report_only: bool = False
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    quick: bool = field(default=False, metadata={"help": "tiny budget (smoke test)"})

    def __post_init__(self) -> None:
        if len(self.far_reach_mm) != 2 or not 0 < self.far_reach_mm[0] < self.far_reach_mm[1]:
            raise SystemExit(f"--far-reach-mm: {self.far_reach_mm} is not two distances min < max in mm; "
                             "give e.g. --far-reach-mm 650 950")
        if self.quick:
            self.per_kind, self.max_draws, self.max_train, self.bootstrap, self.validity_min_steps = 2, 60, 40, 50, 50


def _generator(kind: str, args: Args):
    from asp_gym.generator3d import FrameGenerator

    if kind == "unreachable_part":
        return FrameGenerator(min_parts=3, max_parts=7, reach_mm=tuple(args.far_reach_mm))
    return FrameGenerator(min_parts=3, max_parts=7)


def draw_kind(kind: str, args: Args, robot) -> dict:
    """Frames of ``kind`` found among at most ``max_draws`` labelled draws (seed ``[seed, index of kind]``)."""
    import experts

    gen, rng = _generator(kind, args), np.random.default_rng([args.seed, KINDS.index(kind)])
    found, counts, t0 = [], {}, time.process_time()
    draws = 0
    while draws < args.max_draws and len(found) < args.per_kind:
        a = gen.sample(rng)
        draws += 1
        why = experts.explain_infeasible(a, robot=robot).kind
        label = why.value if why is not None else "feasible"
        counts[label] = counts.get(label, 0) + 1
        if label == kind:
            found.append(a.to_dict())
    print(f"{kind}: {len(found)} found in {draws} draws", flush=True)
    return {"kind": kind, "draws": draws, "found": len(found), "assemblies": found, "drawn_kinds": counts,
            "cpu_seconds": time.process_time() - t0}


def _fit(args: Args, train: list, val: list):
    """The scorer, fitted as feasibility_frames3d fits it (cached)."""
    from agents import FeasibilityScorer, fit_feasibility

    changes = F.scorer_changes(args.scorer)
    if args.validity_min_steps is not None:
        changes["validity_model"] = {"min_steps": args.validity_min_steps}
    policy = None
    if changes["method"] != "validity":
        policy = F._policy(F.Args(suite=args.suite, max_train=args.max_train, out=args.out, threads=args.threads,
                                  quick=args.quick), train)

    def make(path):
        sc = fit_feasibility(train, policy=policy, val_records=val, seed=0, keep_rate=args.keep_rate,
                             num_threads=args.threads, progress=False, **changes)
        sc.save(path)
        return sc

    key = {"suite": args.suite, "scorer": args.scorer, "max_train": args.max_train, "keep_rate": args.keep_rate,
           "validity_min_steps": args.validity_min_steps, "quick": args.quick}
    return cached_file(args.out, "scorer", key, make, FeasibilityScorer.load)


def run(args: Args) -> dict:
    import experts
    from agents.intervals import wilson_interval
    from asp_gym.assembly3d import Assembly3D

    C.setup(args.threads)
    test = experts.load_suite(args.suite, "test-infeasible")
    robot = test.robot
    draws = {}
    for kind in KINDS:
        key = {"version": CACHE_VERSION, "kind": kind, "args": {k: getattr(args, k) for k in (
            "suite", "per_kind", "max_draws", "far_reach_mm", "seed", "quick")}}
        got = C.cached_job(args, f"draw_{kind}", key, lambda kind=kind: draw_kind(kind, args, robot))
        if got is not None:
            draws[kind] = got
    out = {"draws": {k: {x: v for x, v in d.items() if x != "assemblies"} for k, d in draws.items()},
           "robot": robot.name, "by_kind": {}}
    if len(draws) < len(KINDS):
        return out
    train = F._training_records(F.Args(max_train=args.max_train), experts.load_suite(args.suite, "train"))
    val = list(experts.load_suite(args.suite, "val"))
    sc = _fit(args, train, val)
    feasible = [r for r in test if r.feasible]
    neg = sc.scores(feasible)
    out.update({"scorer": sc.name, "threshold": sc.threshold, "feasible_frames": len(feasible)})
    suite_kinds = dict(zip(*np.unique(experts.infeasibility_kinds([r for r in test if not r.feasible]),
                                      return_counts=True), strict=True))
    for kind, d in draws.items():
        pos = sc.scores([Assembly3D.from_dict(x) for x in d["assemblies"]])
        auc, ci = F.bootstrap_auc(np.concatenate([neg, pos]), np.r_[np.ones(len(neg)), np.zeros(len(pos))],
                                  args.bootstrap, 0)
        rej = int((pos < sc.threshold).sum())
        out["by_kind"][kind] = {"n": len(pos), "roc_auc": auc, "roc_auc_ci95": ci,
                                "in_test_infeasible": int(suite_kinds.get(kind, 0)),
                                "rejected": {"count": rej, "of": len(pos), "share": rej / len(pos) if len(pos) else None,
                                             "ci95": wilson_interval(rej, len(pos))}}
    fr = int((neg < sc.threshold).sum())
    out["feasible_rejected"] = {"count": fr, "of": len(neg), "share": fr / len(neg), "ci95": wilson_interval(fr, len(neg))}
    return out


def report(args: Args, res: dict):
    if not res["by_kind"]:
        print("feasibility_frames3d_kinds: the draws are not all stored or computed; nothing to report")
        return None
    rows = []
    for kind in KINDS:
        r, d = res["by_kind"][kind], res["draws"][kind]
        rej, frames = r["rejected"], f"{r['n']} (of {d['draws']:,} draws; {r['in_test_infeasible']} in the suite split)"
        if not r["n"]:  # none found within --max-draws
            rows.append([f"`{kind}`", frames, "-", "-"])
            continue
        lo, hi = r["roc_auc_ci95"]
        rows.append([f"`{kind}`", frames, f"{r['roc_auc']:.3f} [{lo:.3f}, {hi:.3f}]",
                     f"{rej['share']:.3f} [{rej['ci95'][0]:.3f}, {rej['ci95'][1]:.3f}]"])
    fr = res["feasible_rejected"]
    lines = [
        "# Feasibility on the 3D level: the rare infeasibility kinds", "",
        f"Scorer `{res['scorer']}` (the one `feasibility_frames3d` selects on `val`), refitted as there: "
        f"{args.max_train:,} feasible `{args.suite}` `train` records, threshold {res['threshold']:.4g} from `val` "
        f"(keep {args.keep_rate:g} of feasible). Positives: frames of each kind drawn from seed {args.seed} and labelled "
        f"by the exact expert (MuJoCo); `unreachable_part` frames with part centres {args.far_reach_mm[0]:g}-"
        f"{args.far_reach_mm[1]:g} mm from the base (natural: 400-800 mm, so out of the training distribution). "
        f"Negatives: the {res['feasible_frames']} feasible frames of `test-infeasible`. Intervals: 95% stratified "
        "bootstrap (AUC), Wilson (shares).", "",
        C.md_table(["kind", "frames", "ROC AUC [95% CI]", "rejected at the val threshold"], rows, align="llrr"), "",
        f"Feasible frames of `test-infeasible` rejected at the same threshold: {fr['share']:.3f} "
        f"[{fr['ci95'][0]:.3f}, {fr['ci95'][1]:.3f}] ({fr['count']} of {fr['of']}).", "",
        "Kinds among the draws: " + "; ".join(f"{k}: " + ", ".join(f"{a} {b}" for a, b in sorted(d["drawn_kinds"].items()))
                                            for k, d in res["draws"].items()) + ".",
    ]
    return "\n".join(lines), None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.feasibility_frames3d_kinds", Args, argv, __doc__.split("\n\n")[0], run,
                           report)


if __name__ == "__main__":
    main()
