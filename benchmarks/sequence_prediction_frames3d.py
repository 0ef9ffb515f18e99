"""Sequence prediction (4-fold CV) and transfer small to large on the 3D level (``frames3d``), issue 21.

Data: the cached suite ``frames3d-v0`` (:func:`experts.load_suite`). A seeded subset of ``--max-assemblies``
feasible 3-7-part records of its ``train`` split is cut into ``--folds`` folds (seed ``--seed``); fold ``i``'s
planners are trained on the other folds (training seed ``--seed + i``; the networks stop early on a seeded 10%
of their own training assemblies, the only selection made) and tested on fold ``i``. The same folds for every
planner:

* ``thesis`` / ``relational``: the thesis network and the relational network, head ``network`` (model-only);
* ``pairwise`` / ``relational_pairwise``: the learned validity model with the pairwise terms only
  (:class:`agents.validity_model3d.ValidityModel3D`, ``set_terms="none"``), alone (head ``validity``) and
  capping the relational network (head ``network_min_validity``);
* ``setdep`` / ``relational_setdep``: the same learned facts (the same fit) with the set-dependent terms
  (``set_terms="rule"``): GIVEN the stability rule computed from the geometry (:mod:`asp_gym.stability`) and the
  hold budget.

Metrics per held-out assembly: complete-sequence PR AUC of every sequence Algorithm 1 returns, and top-1 replay:
the top-ranked sequence stepped through ``gym.make("AssemblySeq3D-v0")`` reset on the record with its stored
validity table (MuJoCo facts computed when the suite was generated; the env's pure core judges each step).
Rates carry Wilson 95% intervals over the pooled held-out assemblies (:mod:`agents.intervals`).

Transfer: fold models ``0 .. --transfer-seeds - 1`` (three training seeds and training sets, 3-7 parts) plan the
feasible records of ``test-large`` (8-12 parts), top-1 only (``max_sequences=1``, ``--plan-seconds`` per plan);
failed replays are counted by the env's failure reason (:meth:`asp_gym.core3d.FramesValidityTable.reason`).

Writes ``benchmarks/results/sequence_prediction_frames3d.{json,md}``; fold jobs are cached under ``--out``.
Reproduce::

    MUJOCO_GL=egl .venv/bin/python -m benchmarks.sequence_prediction_frames3d
    MUJOCO_GL=egl .venv/bin/python -m benchmarks.sequence_prediction_frames3d --quick    # smoke test
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/sequence_prediction_frames3d.py: run it from the repository root as "
                     "`python -m benchmarks.sequence_prediction_frames3d`") from None
from benchmarks.sequence_prediction_frames3d_report import PLANNERS, report

CACHE_VERSION = 1


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``)."""

    suite: str = "frames3d-v0"
    max_assemblies: int = 800
    """feasible 3-7-part records of the suite's train split used (0: all)"""
    folds: int = 4
    max_folds: int = 3
    """evaluate only folds 0 .. max_folds - 1 (0: all)"""
    epochs: int = 10
    """max network epochs per fold"""
    patience: int = 3
    validity_min_steps: int = 2000
    transfer_split: str = "test-large"
    transfer_seeds: int = 3
    """fold models also tested on the transfer split"""
    plan_seconds: float = 3.0
    """time budget of one transfer plan [s]"""
    cv_plan_seconds: float = 10.0
    """time budget of one cross-validation plan (every sequence) [s]"""
    learned_stability: bool = False
    """instead of the main rows: fit the validity model with a learned stability rule per fold (jobs learned<i>)
    and plan with it alone, beside the pairwise and given-rule compositions of the same fit"""
    name: str = ""
    """suffix of the result files' name (sequence_prediction_frames3d_<name>)"""
    seed: int = 0
    threads: int = 1
    out: str = "runs/sequence_prediction_frames3d"
    only: str = ""
    """comma list of jobs (fold0, ...) this process computes"""
    report_only: bool = False
    results_dir: str = ""
    """where the result files go (default benchmarks/results)"""
    quick: bool = False
    """tiny budget (smoke test)"""
    progress: bool = False

    def __post_init__(self) -> None:
        if self.quick:
            self.max_assemblies, self.folds, self.epochs, self.patience = 24, 2, 1, 1
            self.validity_min_steps, self.transfer_seeds, self.plan_seconds, self.max_folds = 20, 1, 5.0, 0


def _subset(args: Args) -> list:
    import experts

    data = experts.load_suite(args.suite, "train").feasible_only().filter(lambda r: 3 <= r.num_parts <= 7)
    recs = list(data)
    order = np.random.default_rng(args.seed).permutation(len(recs))
    if args.max_assemblies:
        order = order[:args.max_assemblies]
    return [recs[i] for i in order]


def _transfer_records(args: Args) -> list:
    import experts

    recs = [r for r in experts.load_suite(args.suite, args.transfer_split) if r.feasible]
    return recs[:6] if args.quick else recs


def _policies(train_recs: list, args: Args, seed: int) -> dict:
    """The fold's planners by id (:data:`PLANNERS`), trained on ``train_recs``."""
    import agents
    from agents.validity_model3d import ValidityModel3DConfig, fit_validity_model3d

    common = dict(train=agents.TrainConfig.thesis(), epochs=args.epochs, patience=args.patience, seed=seed,
                  num_threads=args.threads, progress=args.progress, validity=False)
    thesis = agents.train_bc(train_recs, network="thesis", **common)
    relational = agents.train_bc(train_recs, network="relational", **common)
    vm = fit_validity_model3d(train_recs, ValidityModel3DConfig(min_steps=args.validity_min_steps), seed=seed,
                              num_threads=args.threads, progress=args.progress)
    out = {"thesis": thesis, "relational": relational}
    for tag, terms in (("pairwise", "none"), ("setdep", "rule")):
        pol = agents.BCPolicy(relational.model, validity=vm.with_set_terms(terms), train_info=relational.train_info)
        out[tag] = pol.with_search(head="validity")
        out[f"relational_{tag}"] = pol.with_search(head="network_min_validity")
    out["_info"] = {"thesis": _train_summary(thesis), "relational": _train_summary(relational),
                    "validity": {k: v for k, v in vm.train_info.items() if k != "history"}
                    | {"final": vm.train_info["history"][-1]}}
    return out


def _train_summary(pol) -> dict:
    ti = pol.train_info
    return {"epochs_run": len(ti["history"]), "best_epoch": ti["best_epoch"], "train_seconds": ti["train_seconds"],
            "parameters": sum(p.numel() for p in pol.model.parameters()),
            "num_train_samples": ti["num_train_samples"]}


def _replay(env, rec, sequence) -> tuple[bool, str | None]:
    from asp_gym.episodes import PooledAssembly

    _, info = env.reset(options={"assembly": PooledAssembly(rec.assembly, rec.table)})
    for a in sequence:
        _, _, term, trunc, info = env.step(int(a))
        if term or trunc:
            break
    return bool(info.get("is_success")), info.get("failure")


def _evaluate(pol, recs: list, env, *, all_sequences: bool, plan_seconds: float | None = None) -> dict:
    """Per record: size, top-1 replay, failure reason, sequence AUC (``all_sequences``), plan time."""
    from agents.metrics import sequence_metrics

    rows = []
    for rec in recs:
        t0 = time.perf_counter()
        plans = pol.plan(rec.assembly, max_sequences=None if all_sequences else 1, time_budget_s=plan_seconds)
        ms = 1000.0 * (time.perf_counter() - t0)
        ok, why = _replay(env, rec, plans[0].sequence) if plans else (False, "no_sequence")
        row = {"parts": int(rec.num_parts), "replay": bool(ok), "failure": None if ok else str(why), "plan_ms": ms}
        if all_sequences:
            row["seq_auc"] = sequence_metrics(rec.num_parts, plans, list(rec.solution.sequences()), [1]).auc
        rows.append(row)
    return {"rows": rows}


def _table_errors(vm, recs: list) -> dict:
    """Share of (state, unplaced part) pairs over every state whose thresholded validity differs from the table."""
    out = {}
    for terms in ("none", "rule", "learned")[:3 if vm.stability_fitted else 2]:
        m = vm.with_set_terms(terms)
        wrong = total = 0
        for rec in recs:
            n = rec.num_parts
            states = np.arange(1 << n, dtype=np.int64)
            truth = rec.table.valid_action_masks(states)
            pred = m.valid_probabilities(rec.assembly, states) >= 0.5
            unplaced = ((states[:, None] >> np.arange(n)) & 1) == 0
            wrong += int((truth != pred)[unplaced].sum())
            total += int(unplaced.sum())
        out[terms] = {"wrong": wrong, "pairs": total}
    return out


def _fold(args: Args, i: int, train_recs: list, test_recs: list, transfer: list) -> dict:
    import gymnasium as gym

    import asp_gym  # noqa: F401  (registers the envs)

    t0 = time.perf_counter()
    pols = _policies(train_recs, args, args.seed + i)
    print(f"fold {i}: trained in {time.perf_counter() - t0:.0f} s", flush=True)
    env = gym.make("AssemblySeq3D-v0", max_parts=24)
    res = {"fold": i, "train": len(train_recs), "test": len(test_recs), "training": pols.pop("_info"),
           "cv": {}, "transfer": {}}
    res["validity_errors"] = _table_errors(pols["setdep"].validity, test_recs)
    for pid in (p for p in PLANNERS if p in pols):
        print(f"fold {i}: {pid}", flush=True)
        res["cv"][pid] = _evaluate(pols[pid], test_recs, env, all_sequences=True, plan_seconds=args.cv_plan_seconds)
        if i < args.transfer_seeds:
            res["transfer"][pid] = _evaluate(pols[pid], transfer, env, all_sequences=False,
                                             plan_seconds=args.plan_seconds)
    return res


class _ScorerPlanner:
    """``plan(assembly, **search fields)`` of Algorithm 1 over one step scorer."""

    def __init__(self, scorer) -> None:
        self.scorer = scorer

    def plan(self, assembly, **changes):
        from agents.search import SearchConfig, plan

        return plan(self.scorer, assembly, SearchConfig(**changes))


def _learned_fold(args: Args, i: int, train_recs: list, test_recs: list, transfer: list) -> dict:
    """The learned-stability job of fold ``i``: one fit, three compositions, head validity."""
    import gymnasium as gym

    import agents
    import asp_gym  # noqa: F401  (registers the envs)
    from agents.validity_model3d import ValidityModel3DConfig, fit_validity_model3d

    t0 = time.perf_counter()
    vm = fit_validity_model3d(train_recs, ValidityModel3DConfig(min_steps=args.validity_min_steps, set_terms="learned"),
                              seed=args.seed + i, num_threads=args.threads, progress=args.progress)
    print(f"fold {i}: fitted in {time.perf_counter() - t0:.0f} s", flush=True)
    env = gym.make("AssemblySeq3D-v0", max_parts=24)
    res = {"fold": i, "train": len(train_recs), "test": len(test_recs), "cv": {}, "transfer": {},
           "training": {"validity": {k: v for k, v in vm.train_info.items() if k != "history"}},
           "validity_errors": _table_errors(vm, test_recs)}
    for pid, terms in (("pairwise", "none"), ("setdep", "rule"), ("setdep_learned", "learned")):
        pol = _ScorerPlanner(agents.ValidityScorer(vm.with_set_terms(terms)))
        print(f"fold {i}: {pid}", flush=True)
        res["cv"][pid] = _evaluate(pol, test_recs, env, all_sequences=True, plan_seconds=args.cv_plan_seconds)
        if i < args.transfer_seeds:
            res["transfer"][pid] = _evaluate(pol, transfer, env, all_sequences=False, plan_seconds=args.plan_seconds)
    return res


def run(args: Args) -> dict:
    C.setup(args.threads)
    recs = _subset(args)
    transfer = _transfer_records(args)
    folds = np.arange(len(recs)) % args.folds
    out = {"num_used": len(recs), "by_size": {}, "folds": [], "transfer_records": len(transfer)}
    for n in sorted({r.num_parts for r in recs}):
        out["by_size"][str(n)] = sum(r.num_parts == n for r in recs)
    for i in range(min(args.folds, args.max_folds or args.folds)):
        train_recs = [r for r, f in zip(recs, folds, strict=True) if f != i]
        test_recs = [r for r, f in zip(recs, folds, strict=True) if f == i]
        key = {"version": CACHE_VERSION, "fold": i, "args": {k: getattr(args, k) for k in (
            "suite", "max_assemblies", "folds", "epochs", "patience", "validity_min_steps", "transfer_split",
            "transfer_seeds", "plan_seconds", "cv_plan_seconds", "seed", "quick")}}
        job = _learned_fold if args.learned_stability else _fold
        res = C.cached_job(args, f"{'learned' if args.learned_stability else 'fold'}{i}", key,
                           lambda i=i, a=train_recs, b=test_recs, job=job: job(args, i, a, b, transfer))
        if res is not None:
            out["folds"].append(res)
    return out


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.sequence_prediction_frames3d", Args, argv, __doc__.split("\n\n")[0], run,
                           report)


if __name__ == "__main__":
    main()
