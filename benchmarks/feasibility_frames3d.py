"""Feasibility on the 3D level (issue 21): every scorer's ROC AUC per infeasibility kind on the suite
``frames3d-v0``, and the best scorer in ``FeasibilityFilter`` on ``AssemblySeq3D-v0`` episodes.

* One relational BC network (``agents.train_bc(..., validity=False)`` on frames3d records: the 3D graph, whose state holds
  each placed part's stable and held flags from the level's analytic stability rule) is trained on
  ``--max-train`` feasible records of the ``train`` split (a seeded subset). Every scorer reuses it
  (``agents.fit_feasibility(train, method, policy=..., val_records=val)``) and learns from feasible
  records only. No scorer calls the simulator or reads a validity table at score time.
* Thresholds (the quantile rule: keep ``--keep-rate`` of feasible ``val`` assemblies) and the flow's epoch
  come from the ``val`` split, which no model was trained on; the best scorer is the one with the highest
  ``val`` ROC AUC. ``test-infeasible`` (250 feasible + 250 infeasible) and ``test`` (3-7 parts, 10%
  infeasible) are each evaluated once: ROC AUC over all and per infeasibility kind
  (:func:`experts.infeasibility_kinds`: each kind's infeasible records against all feasible ones), with
  95% stratified bootstrap intervals over assemblies.
* The filter: ``FeasibilityFilter(gym.make("AssemblySeq3D-v0"), best scorer, on_reject="terminate")`` on
  every assembly of the ``test`` split (its stored tables: no MuJoCo at reset): the shares of infeasible
  and of feasible episodes rejected, with Wilson intervals.

Writes ``benchmarks/results/feasibility_frames3d.{json,md}``.

Reproduce::

    .venv/bin/python -m benchmarks.feasibility_frames3d            # the committed run
    .venv/bin/python -m benchmarks.feasibility_frames3d --quick    # smoke test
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
    raise SystemExit("benchmarks/feasibility_frames3d.py: run it from the repository root as "
                     "`python -m benchmarks.feasibility_frames3d`") from None
from benchmarks.feasibility import _split_names  # scorer names of a comma list (their brackets hold commas)
from benchmarks.feasibility_models import parse_scorer
from benchmarks.model_cache import cached_file

DEFAULT_SCORERS = ("joint[latent, relational, final stability],joint[latent, relational],"
                   "set_size[single, relational, final stability],set_size[single, relational],"
                   "flow[latent, relational],ocsvm[latent, relational],validity,flow[validity]")
THESIS_FLOW_AUC = {"train 5": 0.85, "train 6": 0.83}
"""The thesis's flow on the flat level (Table 5.2: ROC AUC in-size, trained on 5- and 6-part assemblies)."""
EVAL_SPLITS = ("test-infeasible", "test")


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``)."""

    suite: str = "frames3d-v0"
    max_train: int = field(default=2000, metadata={"help": "feasible train records the network learns from"})
    bc_epochs: int = 15
    scorers: str = field(default=DEFAULT_SCORERS, metadata={"help": "comma list of scorer names"})
    keep_rate: float = field(default=0.99, metadata={"help": "quantile rule: share of feasible val kept"})
    flow_epochs: int | None = field(default=None, metadata={"help": "smoke tests only: cap on flow epochs"})
    validity_min_steps: int | None = field(default=None, metadata={
        "help": "optimiser steps of the 3D validity model (None: its default, 4,000)"})
    bootstrap: int = field(default=1000, metadata={"help": "bootstrap resamples of each AUC interval"})
    max_eval: int | None = field(default=None, metadata={"help": "smoke tests only: cap on records per split"})
    out: str = field(default="runs/feasibility_frames3d", metadata={"help": "trained models and job caches"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    seed: int = 0
    threads: int | None = field(default=1, metadata={"help": "torch threads (1 = one core)"})
    progress: bool = False
    quick: bool = field(default=False, metadata={"help": "tiny budget (smoke test)"})

    def __post_init__(self) -> None:
        if self.quick:
            self.max_train, self.bc_epochs, self.flow_epochs, self.bootstrap, self.max_eval = 40, 1, 2, 50, 40
            self.validity_min_steps = 50


def _eval_records(split, cap: int | None) -> list:
    """The records of an evaluation split, the first ``cap`` of each class when capped (smoke tests)."""
    recs = list(split)
    if cap is None:
        return recs
    return [r for r in recs if r.feasible][:cap // 2] + [r for r in recs if not r.feasible][:cap - cap // 2]


def _training_records(args: Args, train) -> list:
    """A seeded subset of ``max_train`` feasible records of the train split, in suite order."""
    feas = [r for r in train if r.feasible]
    if args.max_train >= len(feas):
        return feas
    keep = np.sort(np.random.default_rng(args.seed).choice(len(feas), args.max_train, replace=False))
    return [feas[i] for i in keep]


def _policy(args: Args, records: list):
    """The relational network behaviour-cloned on ``records`` (``train_bc`` defaults of the level, without a
    validity model), cached."""
    from agents import BCPolicy, TrainConfig, train_bc

    def make(path):
        t0 = time.perf_counter()
        pol = train_bc(records, train=TrainConfig.thesis(), epochs=args.bc_epochs, seed=args.seed, num_threads=args.threads,
                       progress=args.progress, validity=False)  # the scorers read the network only
        pol.train_info["wall_seconds"] = time.perf_counter() - t0
        pol.save(path)
        print(f"trained the relational network on {len(records)} records in {pol.train_info['wall_seconds']:.0f} s",
              flush=True)
        return pol

    key = {"suite": args.suite, "max_train": args.max_train, "bc_epochs": args.bc_epochs, "seed": args.seed}
    return cached_file(args.out, "relational", key, make, BCPolicy.load)


def bootstrap_auc(scores, labels, resamples: int, seed: int) -> tuple[float, list[float] | None]:
    """ROC AUC of ``scores`` (higher = feasible) for ``labels`` (1 feasible) and its 95% interval from a
    bootstrap that resamples each class separately (``None`` without both classes)."""
    s, y = np.asarray(scores, dtype=np.float64), np.asarray(labels, dtype=bool)
    pos, neg = s[y], s[~y]
    if not len(pos) or not len(neg):
        return float("nan"), None

    def auc(p: np.ndarray, n: np.ndarray) -> float:
        n = np.sort(n)
        below = np.searchsorted(n, p, side="left")
        ties = np.searchsorted(n, p, side="right") - below
        return float((below + 0.5 * ties).sum() / (len(p) * len(n)))

    rng = np.random.default_rng(seed)
    boots = [auc(rng.choice(pos, len(pos)), rng.choice(neg, len(neg))) for _ in range(resamples)]
    return auc(pos, neg), [float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))]


def _metrics(scores, labels, kinds, threshold: float, args: Args) -> dict:
    """AUC over all and per kind (with intervals), and the threshold's rates (Wilson intervals)."""
    from agents.intervals import wilson_interval

    s, y, k = np.asarray(scores), np.asarray(labels, dtype=bool), np.asarray(kinds)
    auc, ci = bootstrap_auc(s, y, args.bootstrap, args.seed)
    out = {"n": int(len(s)), "feasible": int(y.sum()), "infeasible": int((~y).sum()), "roc_auc": auc,
           "roc_auc_ci95": ci, "by_kind": {}}
    for kind in sorted(set(k[~y].tolist())):
        m = y | (k == kind)
        a, c = bootstrap_auc(s[m], y[m], args.bootstrap, args.seed)
        out["by_kind"][kind] = {"n": int((k == kind).sum()), "roc_auc": a, "roc_auc_ci95": c}
    keep = s >= threshold
    for name, cls, hit in (("feasible_rejected", y, ~keep), ("infeasible_rejected", ~y, ~keep)):
        n, h = int(cls.sum()), int((hit & cls).sum())
        out[name] = {"share": h / n if n else None, "count": h, "of": n, "ci95": wilson_interval(h, n)}
    return out


def scorer_changes(name: str) -> dict:
    """The fit_feasibility changes of a scorer name: :func:`benchmarks.feasibility_models.parse_scorer`'s,
    ``joint[vectors, network]``, and ``[..., final stability]`` for ``set_size.final_stability``."""
    base = name.replace(", final stability]", "]")
    if base.startswith("joint["):  # joint[vectors, network]
        vectors, network = [x.strip() for x in base[len("joint["):-1].split(",")]
        return {"method": "joint", "vectors": vectors, "network": network,
                "set_size": {"final_stability": base != name}}
    changes = parse_scorer(base)
    if changes["method"] == "set_size":  # explicit either way: the level's default config has it on
        changes["set_size"]["final_stability"] = base != name
    elif base != name:
        raise SystemExit(f"--scorers: {name!r}: 'final stability' is an option of set_size only")
    return changes


def _slug(name: str) -> str:
    return name.replace(" ", "").replace(",", "+").replace("[", "_").replace("]", "")


def _scorer(args: Args, name: str, pol, train: list, val: list):
    """Scorer ``name`` fitted with ``pol``'s network on ``train``, its threshold from ``val``; cached."""
    from agents import FeasibilityScorer, fit_feasibility
    from agents.feasibility import FlowConfig

    changes = scorer_changes(name)
    if args.flow_epochs is not None:
        changes["flow"] = FlowConfig(epochs=args.flow_epochs)
    if args.validity_min_steps is not None and changes.get("vectors", changes["method"]) == "validity":
        changes["validity_model"] = {"min_steps": args.validity_min_steps}

    def make(path):
        t0 = time.perf_counter()
        sc = fit_feasibility(train, policy=pol, val_records=val, seed=args.seed, keep_rate=args.keep_rate,
                             num_threads=args.threads, progress=False, **changes)
        sc.train_info["fit_seconds_total"] = time.perf_counter() - t0
        sc.save(path)
        return sc

    key = {"suite": args.suite, "max_train": args.max_train, "bc_epochs": args.bc_epochs, "seed": args.seed,
           "keep_rate": args.keep_rate, "flow_epochs": args.flow_epochs, "max_eval": args.max_eval, "scorer": name,
           **({"validity_min_steps": args.validity_min_steps} if args.validity_min_steps is not None else {})}
    return cached_file(args.out, f"scorer_{_slug(name)}", key, make, FeasibilityScorer.load)


def _scorer_job(args: Args, sc, val: list, evals: dict) -> dict:
    """The val and test metrics of the fitted scorer ``sc``."""
    from experts import infeasibility_kinds

    res = {"scorer": sc.name, "threshold": sc.threshold, "splits": {},
           "train_info": {k: v for k, v in sc.train_info.items() if k != "flow"}}
    for split, recs in {"val": val, **evals}.items():
        t = time.perf_counter()
        s = sc.scores(recs)
        res["splits"][split] = _metrics(s, [r.feasible for r in recs], infeasibility_kinds(recs), sc.threshold, args)
        res["splits"][split]["score_ms_mean"] = 1000 * (time.perf_counter() - t) / max(len(recs), 1)
    print(f"{sc.name}: val AUC {res['splits']['val']['roc_auc']:.3f}, test-infeasible AUC "
          f"{res['splits']['test-infeasible']['roc_auc']:.3f}", flush=True)
    return res


def _filter_job(args: Args, sc, natural: list) -> dict:
    """``FeasibilityFilter(on_reject="terminate")`` with the fitted scorer ``sc`` over every natural episode."""
    import gymnasium as gym

    import asp_gym  # noqa: F401  (registers the envs)
    from agents.intervals import wilson_interval
    from asp_gym.wrappers import FeasibilityFilter

    env = FeasibilityFilter(gym.make("AssemblySeq3D-v0", max_parts=max(r.num_parts for r in natural)), sc,
                            on_reject="terminate")
    counts = {True: [0, 0], False: [0, 0]}  # feasible -> [episodes, rejected]
    lat = []
    for k, r in enumerate(natural):
        t0 = time.perf_counter()
        _, info = env.reset(seed=args.seed + k, options={"assembly": r})  # the record: its stored table
        lat.append(1000 * (time.perf_counter() - t0))
        counts[bool(r.feasible)][0] += 1
        counts[bool(r.feasible)][1] += bool(info["rejected"])
    stats = env.stats()
    env.close()
    out = {"scorer": sc.name, "threshold": sc.threshold, "episodes": len(natural),
           "reset_ms_median": float(np.median(lat)), "wrapper_stats": stats}
    for label, feas in (("infeasible", False), ("feasible", True)):
        n, h = counts[feas]
        out[f"{label}_rejected"] = {"share": h / n if n else None, "count": h, "of": n, "ci95": wilson_interval(h, n)}
    return out


def run(args: Args) -> dict:
    import os

    import experts

    C.setup(args.threads)
    names = _split_names(args.scorers)
    for s in names:
        scorer_changes(s)
    t_start = time.perf_counter()
    suite = {s: experts.load_suite(args.suite, s) for s in ("train", "val", *EVAL_SPLITS)}
    train = _training_records(args, suite["train"])
    val = _eval_records(suite["val"], args.max_eval)
    evals = {s: _eval_records(suite[s], args.max_eval) for s in EVAL_SPLITS}
    pol = _policy(args, train)
    data_key = {"suite": args.suite, "max_train": args.max_train, "bc_epochs": args.bc_epochs, "seed": args.seed,
                "keep_rate": args.keep_rate, "flow_epochs": args.flow_epochs, "bootstrap": args.bootstrap,
                "max_eval": args.max_eval,
                **({"validity_min_steps": args.validity_min_steps} if args.validity_min_steps is not None else {})}
    by_scorer = {s: C.cached_job(args, f"scorer_{_slug(s)}", {**data_key, "scorer": s},
                                 lambda s=s: _scorer_job(args, _scorer(args, s, pol, train, val), val, evals))
                 for s in names}
    best = max(names, key=lambda s: by_scorer[s]["splits"]["val"]["roc_auc"])
    natural = evals["test"]
    wrapper = C.cached_job(args, "filter", {**data_key, "scorer": best, "episodes": len(natural)},
                           lambda: _filter_job(args, _scorer(args, best, pol, train, val), natural))
    from benchmarks.code_version import code_version

    return {"suite": args.suite, "code": code_version(), "train_records": len(train), "val_records": len(val),
            "eval_records": {s: len(r) for s, r in evals.items()},
            "network": {"variant": pol.config.variant, "level": pol.config.features.level,
                        "train_seconds": pol.train_info.get("wall_seconds")},
            "by_scorer": by_scorer, "best": best, "selected_on": "val ROC AUC", "filter": wrapper,
            "thesis_flow_auc_flat": THESIS_FLOW_AUC, "load_average_1min": os.getloadavg()[0],
            "wall_seconds": time.perf_counter() - t_start}


def _ci(c) -> str:
    return "-" if not c else f"[{c[0]:.3f}, {c[1]:.3f}]"


def _share(d: dict) -> str:
    return "-" if d["share"] is None else f"{100 * d['share']:.1f}% ({d['count']}/{d['of']}, {_ci(d['ci95'])})"


def _targets(res: dict, min_records: int = 10) -> str:
    """Issue 21's targets, read off the result: AUC >= 0.90 for every kind with the best scorer (kinds with
    fewer than ``min_records`` records are not judged), and the filter's rejection shares."""
    best = res["by_scorer"][res["best"]]["splits"]["test-infeasible"]["by_kind"]
    judged = {k: v for k, v in best.items() if v["n"] >= min_records}
    met = [k for k, v in judged.items() if v["roc_auc"] >= 0.90]
    missed = [f"{k} ({v['roc_auc']:.3f})" for k, v in judged.items() if v["roc_auc"] < 0.90]
    w = res["filter"]
    inf, feas = w["infeasible_rejected"]["share"], w["feasible_rejected"]["share"]
    return (f"Targets (issue 21), best scorer on `test-infeasible`, kinds with at least {min_records} records: "
            f"AUC >= 0.90 met for {', '.join(met) or 'none'}; missed for {', '.join(missed) or 'none'}. Filter: "
            f"{100 * inf:.1f}% of infeasible episodes rejected (target >= 95%: {'met' if inf >= 0.95 else 'missed'}), "
            f"{100 * feas:.1f}% of feasible ones (target <= 2%: {'met' if feas <= 0.02 else 'missed'}).")


def report(args: Args, res: dict):
    kinds = sorted({k for r in res["by_scorer"].values() for sp in EVAL_SPLITS for k in r["splits"][sp]["by_kind"]})
    steps = ("" if args.validity_min_steps is None
             else f" (the validity model trained {args.validity_min_steps} optimiser steps, not its default 4,000)")
    lines = ["# Feasibility on the 3D level (frames3d-v0)", "",
             f"One relational network, behaviour-cloned on {res['train_records']} feasible `train` records "
             f"({args.bc_epochs} epochs, seed {args.seed}); every scorer reuses it and learns from feasible records "
             "only; what each is given: the part poses and types and, in the network's state, the placed parts' "
             "stable / held flags of the level's analytic stability rule (no simulator, no validity table, no env "
             "mask at score time); the `final stability` rows are also given that rule applied to the finished "
             "frame (one that does not stand is rejected). The `validity` rows (the 3D learned validity model, "
             "`set_terms=\"rule\"`: its best sequence score; `flow[validity]`: a flow on its per-assembly "
             "summary) learn the reach / blocking / holder facts from the validity tables of the feasible `train` "
             "records (the simulator's labels, at training time only) and are given the level's analytic "
             f"stability rule and hold budget at score time{steps}. Thresholds keep {args.keep_rate:.0%} of feasible "
             "`val` records; the best scorer "
             f"is chosen on `val` ROC AUC: **{res['best']}**. Intervals: 95%, stratified bootstrap over assemblies "
             f"({args.bootstrap} resamples) for AUCs, Wilson for shares.", ""]
    for sp in ("val", *EVAL_SPLITS):
        rows = []
        for r in res["by_scorer"].values():
            m = r["splits"][sp]
            rows.append([r["scorer"], f"{m['roc_auc']:.3f} {_ci(m['roc_auc_ci95'])}"]
                        + [(f"{m['by_kind'][k]['roc_auc']:.3f} {_ci(m['by_kind'][k]['roc_auc_ci95'])}"
                            if k in m["by_kind"] else "-") for k in kinds]
                        + [_share(m["feasible_rejected"]), _share(m["infeasible_rejected"])])
        m0 = next(iter(res["by_scorer"].values()))["splits"][sp]
        counts = ", ".join(f"{k} {v['n']}" for k, v in m0["by_kind"].items())
        lines += [f"## `{sp}`: {m0['feasible']} feasible, {m0['infeasible']} infeasible ({counts})", "",
                  C.md_table(["scorer", "ROC AUC", *kinds, "feasible rejected", "infeasible rejected"], rows), ""]
    lines += ["The thesis's flow (flat level, Table 5.2, in-size): ROC AUC 0.85 (trained on 5 parts) / 0.83 (6 parts); "
              "the flow here is `flow[latent, relational]` on the 3D level.", "", _targets(res), ""]
    w = res["filter"]
    lines += ["## `FeasibilityFilter` on `AssemblySeq3D-v0`", "",
              f"Scorer {w['scorer']} (threshold {w['threshold']:.4g} from `val`), `on_reject=\"terminate\"`, one "
              f"episode per assembly of the `test` split ({w['episodes']} episodes of 3-7 parts, "
              f"{w['infeasible_rejected']['of']} infeasible; held out from every model and threshold).", "",
              C.md_table(["infeasible episodes rejected", "feasible episodes rejected", "reset ms (median)"],
                         [[_share(w["infeasible_rejected"]), _share(w["feasible_rejected"]), w["reset_ms_median"]]]),
              "", f"Load average (1 min) at the end of the run: {res['load_average_1min']:.2f} (2 cores shared).", ""]
    return "\n".join(lines), None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.feasibility_frames3d", Args, argv, __doc__.split("\n\n")[0], run, report)


if __name__ == "__main__":
    main()
