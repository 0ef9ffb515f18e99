"""The Markdown and the aggregate figures of :mod:`benchmarks.sequence_prediction_frames3d`."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np

from agents.intervals import t_interval, wilson_interval
from benchmarks import _common as C

__all__ = ["PLANNERS", "LABELS", "GIVEN", "report", "aggregate"]

PLANNERS = ("thesis", "relational", "pairwise", "relational_pairwise", "setdep", "relational_setdep", "setdep_learned")
"""Planner ids, in report order."""
LABELS = {
    "thesis": "thesis network (head network)",
    "relational": "relational network (head network)",
    "pairwise": "pairwise learned validity model (head validity)",
    "relational_pairwise": "relational network + pairwise validity model (head network_min_validity)",
    "setdep": "set-dependent validity model (head validity)",
    "relational_setdep": "relational network + set-dependent validity model (head network_min_validity)",
    "setdep_learned": "validity model with a learned stability rule (head validity)",
}
_NET = ("the 3D assembly graph (agents/graph_data3d.py); its per-part [stable, held] state flags are computed by "
        "the analytic stability rule from the geometry (asp_gym.stability)")
_PAIR = ("learned: reach and part-blocking per (part, grasp[, other part]) from poses; given: the grasp set and "
         "contact (grounded / placed neighbour) from the geometry")
_SET = (_PAIR + "; learned: holder-blocking per (part, grasp, held part); GIVEN: the stability rule from the "
        "geometry (asp_gym.stability: clusters, stable / held, holders) and the hold budget")
_LEARNED = (_PAIR + "; learned: holder-blocking per (part, grasp, held part) and the stability rule (which placed "
            "parts are held, as a function of the placed set: agents/stability_model3d.py, fitted to every state of the "
            "training tables); given: rigid clusters from the bolted geometry, the holder rule (heaviest member off the "
            "table) and the hold budget")
GIVEN = {"thesis": _NET, "relational": _NET, "pairwise": _PAIR, "relational_pairwise": _NET + "; " + _PAIR,
         "setdep": _SET, "relational_setdep": _NET + "; " + _SET, "setdep_learned": _LEARNED}
"""What each planner is given, next to its result."""
FLAT_FILE = "benchmarks/results/sequence_prediction.json"
_FLAT_KEYS = {"pairwise": "learned validity model alone (head validity)",
              "relational_pairwise": "relational network + learned validity model (head network_min_validity)"}


def _rate(rows: list[dict]) -> dict:
    k, n = sum(r["replay"] for r in rows), len(rows)
    ci = wilson_interval(k, n)
    return {"successes": k, "trials": n, "rate": k / n if n else None, "ci95": list(ci) if ci else None}


def _auc(rows: list[dict]) -> dict:
    """Mean per-assembly sequence AUC per size and their macro mean over sizes."""
    by: dict[int, list[float]] = {}
    for r in rows:
        if r.get("seq_auc") is not None:
            by.setdefault(r["parts"], []).append(r["seq_auc"])
    per = {n: float(np.mean(v)) for n, v in sorted(by.items())}
    return {"by_size": per, "macro": float(np.mean(list(per.values()))) if per else None}


def aggregate(res: dict) -> dict:
    """Pooled CV and transfer figures per planner, with 95% intervals."""
    out = {"cv": {}, "transfer": {}}
    folds = res["folds"]
    for pid in PLANNERS:
        rows = [r for f in folds for r in f["cv"].get(pid, {"rows": []})["rows"]]
        if rows:
            out["cv"][pid] = _cv(pid, folds, rows)
        seeds = [f["transfer"][pid]["rows"] for f in folds if pid in f.get("transfer", {})]
        if seeds:
            out["transfer"][pid] = _transfer(seeds)
    return out


def _cv(pid: str, folds: list, rows: list) -> dict:
    macros = [_auc(f["cv"][pid]["rows"])["macro"] for f in folds if pid in f["cv"]]
    auc_ci = t_interval([m for m in macros if m is not None])
    by_size = {n: {"replay": _rate([r for r in rows if r["parts"] == n]),
                   "seq_auc": _auc([r for r in rows if r["parts"] == n])["macro"]}
               for n in sorted({r["parts"] for r in rows})}
    return {"replay": _rate(rows), "seq_auc_macro": _auc(rows)["macro"],
            "seq_auc_per_fold": macros, "seq_auc_t95": list(auc_ci) if auc_ci else None,
            "replay_per_fold": [_rate(f["cv"][pid]["rows"])["rate"] for f in folds if pid in f["cv"]],
            "by_size": by_size, "failures": dict(Counter(r["failure"] for r in rows if not r["replay"]))}


def _transfer(seeds: list[list[dict]]) -> dict:
    pooled = [r for s in seeds for r in s]
    rates = [_rate(s)["rate"] for s in seeds]
    t95 = t_interval(rates)
    return {"replay": _rate(pooled), "per_seed": rates, "t95": list(t95) if t95 else None,
            "by_size": {n: _rate([r for r in pooled if r["parts"] == n]) for n in sorted({r["parts"] for r in pooled})},
            "failures": dict(Counter(r["failure"] for r in pooled if not r["replay"])),
            "plan_ms_median": float(np.median([r["plan_ms"] for r in pooled]))}


def _flat() -> dict:
    """The flat level's learned-validity figures (committed file), by planner id."""
    path = C.RESULTS_DIR / "sequence_prediction.json"
    if not path.exists():
        return {}
    d = json.loads(path.read_text())
    out = {}
    for pid, key in _FLAT_KEYS.items():
        p = d.get("planners", {}).get(key)
        if p:
            out[pid] = {"replay": float(np.mean(p["replay_success"])), "seq_auc_macro": float(np.mean(p["seq_auc_macro"])),
                        "folds": p["folds"], "source": f"{FLAT_FILE}: {key!r}"}
    return out


def _ci(r: dict) -> str:
    lo, hi = r["ci95"] if r.get("ci95") else (float("nan"), float("nan"))
    return f"{r['rate']:.3f} [{lo:.3f}, {hi:.3f}] ({r['successes']}/{r['trials']})"


def _t(v, ci) -> str:
    if v is None:
        return "-"
    return f"{v:.3f}" + (f" [{ci[1]:.3f}, {ci[2]:.3f}]" if ci else "")


def _failures(f: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(f.items(), key=lambda kv: -kv[1])) or "-"


def _cv_section(args, res: dict, agg: dict) -> list[str]:
    f0 = res["folds"][0]
    sizes = ", ".join(f"{v} of {k} parts" for k, v in res["by_size"].items())
    lines = [
        "# Sequence prediction and transfer on the 3D level (`frames3d`)", "",
        f"{args.folds}-fold cross-validation (seed {args.seed}) over a seeded subset of {res['num_used']} feasible "
        f"3-7-part records of `{args.suite}` `train` ({sizes}); {len(res['folds'])} fold(s) evaluated, each "
        f"{f0['train']} training / {f0['test']} test assemblies, the same folds for every planner. "
        + (f"Networks: at most {args.epochs} epochs, early stopping (patience {args.patience}) on a seeded 10% of the "
           f"fold's own training assemblies; training seed {args.seed} + fold. " if "thesis" in agg["cv"] else "")
        + f"Validity model: one fit per fold (at least {args.validity_min_steps} optimiser steps, seed {args.seed} + "
        f"fold), composed {len(f0['validity_errors'])} ways. Planner: Algorithm 1, every complete "
        f"sequence returned within {args.cv_plan_seconds:g} s per plan (threshold: the head's default: 0.5 network / "
        "validity, 0.05 network_min_validity). "
        "Top-1 replay: the top sequence stepped through `AssemblySeq3D-v0` reset on the record with its stored "
        "table. Replay intervals: Wilson 95% over the pooled held-out assemblies; AUC intervals: Student t 95% "
        "over the folds' macro AUCs.", "",
        C.md_table(["planner", "top-1 replay [95% CI]", "seq AUC (macro) [95% CI]", "failed replays by reason"],
                   [[LABELS[p], _ci(a["replay"]), _t(a["seq_auc_macro"], a["seq_auc_t95"]), _failures(a["failures"])]
                    for p, a in agg["cv"].items()], align="lrrl"), "",
        "Per size (top-1 replay / seq AUC):", "",
    ]
    sizes_ = sorted({n for a in agg["cv"].values() for n in a["by_size"]})
    lines.append(C.md_table(["planner", *[f"{n} parts" for n in sizes_]],
                            [[LABELS[p], *[f"{a['by_size'][n]['replay']['rate']:.3f} / {a['by_size'][n]['seq_auc']:.3f}"
                                           if n in a["by_size"] else "-" for n in sizes_]]
                             for p, a in agg["cv"].items()], align="l" + "r" * len(sizes_)))
    lines += ["", "What each planner is given:", ""]
    lines += [f"* **{LABELS[p]}**: {GIVEN[p]}." for p in agg["cv"]]
    errs = [f["validity_errors"] for f in res["folds"]]
    terms = [t for t in ("none", "rule", "learned") if all(t in e for e in errs)]
    share = {t: sum(e[t]["wrong"] for e in errs) / max(1, sum(e[t]["pairs"] for e in errs)) for t in terms}
    names = {"none": "pairwise terms only", "rule": "with the set-dependent terms of the given rule",
             "learned": "with the learned stability rule"}
    lines += ["", "Thresholded validity model against the held-out tables, over every state and unplaced part "
              "(share of the pairs wrong): " + "; ".join(f"{names[t]} {100 * share[t]:.2f}%" for t in terms) + "."]
    return lines


def _drop_section(agg: dict) -> list[str]:
    flat = _flat()
    rows = []
    for pid in ("pairwise", "relational_pairwise"):
        if pid in flat and pid in agg["cv"]:
            f, d = flat[pid], agg["cv"][pid]
            rows.append([LABELS[pid], f"{f['replay']:.3f}", _ci(d["replay"]), f"{d['replay']['rate'] - f['replay']:+.3f}",
                         f"{f['seq_auc_macro']:.3f}", f"{d['seq_auc_macro']:.3f}",
                         f"{d['seq_auc_macro'] - f['seq_auc_macro']:+.3f}"])
    if not rows:
        return []
    return ["", "## The pairwise learned validity model's drop, flat level against 3D level", "",
            f"Flat figures: `{FLAT_FILE}` (the same planners on `AssemblySeq-v0`, 4-fold CV, fold 0 of the 20k "
            "dataset, 4,500 held-out assemblies).", "",
            C.md_table(["planner", "flat top-1 replay", "3D top-1 replay [95% CI]", "change", "flat seq AUC",
                        "3D seq AUC", "change"], rows, align="lrrrrrr")]


def _transfer_section(args, res: dict, agg: dict) -> list[str]:
    if not agg["transfer"]:
        return []
    n_seeds = max(len(a["per_seed"]) for a in agg["transfer"].values())
    lines = ["", "## Transfer: trained on 3-7 parts, tested on 8-12", "",
             f"The fold models 0..{n_seeds - 1} (each trained on its fold's 3-7-part training assemblies, seed "
             f"{args.seed} + fold) plan the {res['transfer_records']} feasible records of `{args.suite}` "
             f"`{args.transfer_split}`; top-1 sequence only (`max_sequences=1`, at most {args.plan_seconds:g} s per "
             "plan), replayed through `AssemblySeq3D-v0`. Pooled rate with Wilson 95% interval; mean over the seeds "
             "with Student t 95% interval.", "",
             C.md_table(["planner", "top-1 replay, pooled [95% CI]", "per seed", "mean [t 95%]",
                         "failed replays by reason", "plan ms (median)"],
                        [[LABELS[p], _ci(a["replay"]), ", ".join(f"{x:.3f}" for x in a["per_seed"]),
                          _t(a["t95"][0], a["t95"]) if a["t95"] else "-", _failures(a["failures"]),
                          f"{a['plan_ms_median']:.0f}"]
                         for p, a in agg["transfer"].items()], align="lrrrlr"), ""]
    sizes = sorted({n for a in agg["transfer"].values() for n in a["by_size"]})
    lines.append(C.md_table(["planner", *[f"{n} parts" for n in sizes]],
                            [[LABELS[p], *[f"{a['by_size'][n]['rate']:.3f} ({a['by_size'][n]['trials']})"
                                           if n in a["by_size"] else "-" for n in sizes]]
                             for p, a in agg["transfer"].items()], align="l" + "r" * len(sizes)))
    return lines


def report(args, res: dict):
    """(Markdown, no figures) of a run; None when no fold was evaluated."""
    if not res["folds"]:
        print("no fold result stored or computed: nothing to report")
        return None
    agg = aggregate(res)
    res["aggregate"] = agg
    res["flat_reference"] = _flat()
    res["given"] = GIVEN
    lines = _cv_section(args, res, agg) + _drop_section(agg) + _transfer_section(args, res, agg)
    for f in res["folds"]:  # the per-assembly rows stay in the job cache; the result file keeps per-fold summaries
        for part in ("cv", "transfer"):
            f[part] = {pid: {"replay": _rate(v["rows"]), **({"seq_auc": _auc(v["rows"])} if part == "cv" else {})}
                       for pid, v in f.get(part, {}).items()}
    return "\n".join(lines), None
