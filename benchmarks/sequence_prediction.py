"""Sequence prediction, baseline setup (thesis Sec. 5.3.1, Fig. 5.3 / A.1).

k-fold cross-validation (k = 4) over the feasible assemblies of a mixed 3-7 part dataset; each fold's
model is evaluated per assembly size: step-by-step PR AUC, complete-sequence IR PR AUC, P@1..P@10
(threshold 0.5, all sequences), and the success rate of the top-ranked sequence replayed through
``AssemblySeq-v0``. Outputs ``runs/sequence_prediction/`` (results.json, results.md, pr_curves.png,
p_at_k.png).

Run (default budget, about 25 min on 2 cores)::

    .venv/bin/asp-gym generate runs/data/default20k --num 20000 --workers 2     # once
    .venv/bin/python benchmarks/sequence_prediction.py --dataset runs/data/default20k

Full thesis scale: ``--max-assemblies 0 --epochs 33`` (0 = all records).

Each fold's result is stored in ``<out>/folds/fold<i>.json`` (atomically) and reused by a later run with
the same settings, so an interrupted run resumes. On 2 cores, run two single-threaded processes with
``--only-folds 0,2 --threads 1`` and ``--only-folds 1,3 --threads 1``, then ``--report-only``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

import _common as C  # benchmarks/ is sys.path[0] when a script here runs
import numpy as np


@dataclass
class Args:
    dataset: str = field(default="runs/data/default20k", metadata={"help": "dataset directory (asp-gym generate)"})
    out: str = field(default="runs/sequence_prediction", metadata={"help": "output directory"})
    folds: int = field(default=4, metadata={"help": "cross-validation folds (thesis: 4)"})
    max_folds: int | None = field(default=None, metadata={"help": "run only the first N folds"})
    epochs: int = field(default=12, metadata={"help": "max training epochs per fold (thesis: 33)"})
    max_assemblies: int | None = field(default=6000, metadata={"help": "feasible records used (0: all)"})
    variant: str = field(default="improved", metadata={"help": "original | improved"})
    patience: int | None = field(default=3, metadata={"help": "early-stopping patience"})
    lr_schedule: str = field(default="constant", metadata={"help": "constant (thesis) | cosine"})
    validated: bool = field(default=True, metadata={"help": "also plan with the validity table (hybrid)"})
    only_folds: str = field(default="", metadata={"help": "comma list: run only these folds (parallel processes)"})
    report_only: bool = field(default=False, metadata={"help": "only aggregate the stored fold results"})
    models_from: str = field(default="", metadata={"help": "evaluate the fold models of an earlier run's output "
                                                           "directory instead of training (other planner settings); "
                                                           "folds without a stored model are trained"})
    permute_ids: bool = field(default=False, metadata={"help": "number parts and surfaces by a random permutation "
                                                               "in training and planning (augmentation)"})
    fallback: str = field(default="", metadata={"help": "comma list of fallback thresholds for the validated planner"})
    threshold: float = field(default=0.5, metadata={"help": "planner threshold"})
    validity: bool = field(default=False, metadata={"help": "also fit a learned validity model per fold and plan "
                                                            "with it (head 'min') and with it alone (head 'valid')"})
    validity_epochs: int = field(default=10, metadata={"help": "epochs of the validity model"})
    validity_threshold: float = field(default=0.05, metadata={"help": "planner threshold with the validity model"})
    validity_min_steps: int = field(default=4000, metadata={"help": "minimum optimiser steps of the validity model"})
    replay: str = field(default="env", metadata={"help": "env | table: how the top sequence is replayed"})
    seed: int = 0
    threads: int | None = field(default=None, metadata={"help": "torch threads"})
    progress: bool = False


def _fold_path(args: Args, i: int) -> Path:
    return Path(args.out) / "folds" / f"fold{i}.json"


def _fold_key(args: Args) -> dict:
    """The settings a stored fold result must match to be reused."""
    keep = ("dataset", "folds", "epochs", "max_assemblies", "variant", "patience", "threshold", "replay", "seed",
            "lr_schedule", "validated", "models_from", "fallback", "permute_ids", "validity", "validity_epochs",
            "validity_threshold")
    return {k: getattr(args, k) for k in keep}


def _stored_model(run_dir: str, i: int) -> Path:
    """Fold ``i``'s checkpoint in an earlier run's output directory (``models/fold<i>.pt``; ``model.pt`` for
    fold 0 of runs that saved only that one), or None."""
    for p in (Path(run_dir) / "models" / f"fold{i}.pt", *([Path(run_dir) / "model.pt"] if i == 0 else [])):
        if p.exists():
            return p
    return None


def run_fold(args: Args, i: int, train, test) -> dict:
    """Train and evaluate fold ``i``; the result is written atomically to ``out/folds/fold{i}.json``."""
    from agents.evaluation import evaluate_records
    from agents.planner import BCPolicy

    stored = _stored_model(args.models_from, i) if args.models_from else None
    if stored is not None:
        pol = BCPolicy.load(stored, head="expert")
        info = {**pol.train_info, "wall_seconds": pol.train_info.get("wall_seconds", float("nan"))}
        print(f"fold {i}: network from {stored}", flush=True)
    else:
        extra = {"permute_parts": True, "permute_surfaces": True} if args.permute_ids else {}
        pol = C.train(train, args, seed=args.seed + i, **extra)
        pol.save(Path(args.out) / "models" / f"fold{i}.pt", meta={"benchmark": "sequence_prediction", "fold": i})
        if i == 0:
            pol.save(Path(args.out) / "model.pt", meta={"benchmark": "sequence_prediction", "fold": 0})
        info = pol.train_info
    rep = evaluate_records(pol, test, threshold=args.threshold, replay=args.replay)
    row = {"fold": i, "key": _fold_key(args), "train_seconds": info["wall_seconds"],
           "epochs_run": len(info["history"]), "best_epoch": info["best_epoch"], "stopped": info["stopped"],
           "num_train_samples": info["num_train_samples"], **rep.to_dict(),
           "curves": {str(n): c for n, c in rep.curves.items()}}
    print(f"fold {i}: seq AUC macro {rep.seq_auc_macro:.3f}, step AUC macro {rep.step_auc_macro:.3f}, "
          f"replay {rep.replay_success:.3f}, train {info['wall_seconds']:.0f} s", flush=True)
    if args.validated:
        fb = [float(x) for x in args.fallback.split(",") if x.strip()]
        vrep = evaluate_records(pol, test, threshold=args.threshold, replay=args.replay, validate=True,
                                step_metrics=False, fallback_thresholds=fb)
        row["validated"] = vrep.to_dict()
        print(f"fold {i} (validated planner): seq AUC macro {vrep.seq_auc_macro:.3f}, "
              f"replay {vrep.replay_success:.3f}", flush=True)
    if args.validity:
        row.update(_validity_results(args, i, pol, train, test))
    C.write_json_atomic(_fold_path(args, i), row)
    return row


def _validity_results(args: Args, i: int, pol, train, test) -> dict:
    """Fit the learned validity model on the fold's training records; plan with it (heads min and valid)."""
    import time

    from agents.evaluation import evaluate_records
    from agents.planner import BCPolicy
    from agents.validity_model import fit_validity_model

    t0 = time.perf_counter()
    vm = fit_validity_model(train, epochs=args.validity_epochs, seed=args.seed + i, num_threads=args.threads,
                            min_steps=args.validity_min_steps)
    fit_s = time.perf_counter() - t0
    wrong = total = 0
    for r in test:  # state validity of the thresholded model against the simulator's table, every state
        if r.num_parts > 12:
            continue
        states = np.arange(1 << r.num_parts)
        truth = r.solution.table.valid_action_masks(states)
        wrong += int((vm.predict_table(r.assembly).valid_action_masks(states) != truth).sum())
        total += truth.size
    out = {"validity_fit_seconds": fit_s, "validity_state_error": wrong / max(total, 1)}
    for head in ("min", "valid"):
        hp = BCPolicy(pol.model, validity=vm, head=head)
        if head == "valid":  # the policy's default head with a validity model
            hp.save(Path(args.out) / "models" / f"fold{i}_validity.pt",
                    meta={"benchmark": "sequence_prediction", "fold": i})
        rep = evaluate_records(hp, test, threshold=args.validity_threshold, replay=args.replay, step_metrics=False)
        out[f"learned_{head}"] = rep.to_dict()
        print(f"fold {i} (learned validity, head {head}): seq AUC macro {rep.seq_auc_macro:.3f}, "
              f"replay {rep.replay_success:.3f}", flush=True)
    print(f"fold {i}: validity model fit {fit_s:.0f} s, state-validity error {out['validity_state_error']:.2e}",
          flush=True)
    return out


def run(args: Args) -> dict:
    import agents  # noqa: F401

    C.setup(args.seed, args.threads)
    data = C.load_feasible(args.dataset, args.max_assemblies or None, args.seed)
    folds = data.kfold(args.folds, seed=args.seed)
    count = len(folds) if args.max_folds is None else min(args.max_folds, len(folds))
    mine = range(count) if not args.only_folds else [int(x) for x in args.only_folds.split(",")]
    key = C.as_plain(_fold_key(args))
    per_fold = []
    for i in range(count):
        stored = C.read_json(_fold_path(args, i))
        if stored is not None and stored.get("key") == key:
            print(f"fold {i}: reusing {_fold_path(args, i)}", flush=True)
            per_fold.append(stored)
        elif i in mine and not args.report_only:
            per_fold.append(C.as_plain(run_fold(args, i, *folds[i])))
    if len(per_fold) < count:
        print(f"{count - len(per_fold)} of {count} folds not available yet (run the others, then --report-only)")
    curves: dict[int, list] = {}
    for f in per_fold:
        for n, c in f["curves"].items():
            curves.setdefault(int(n), []).append(c)
    sizes = sorted({int(n) for f in per_fold for n in f["by_size"]})
    agg = {}
    for n in sizes:
        rows = [f["by_size"][str(n)] for f in per_fold if str(n) in f["by_size"]]
        agg[n] = {
            "num_assemblies": int(sum(r["num_assemblies"] for r in rows)),
            "seq_auc": [r["seq_auc"] for r in rows],
            "step_auc": [r["step_auc"] for r in rows],
            "replay_success": [r["replay_success"] for r in rows],
            "p_at_k": {k: [r["p_at_k"].get(str(k)) for r in rows] for k in range(1, 11)},
            "plan_ms_median": [r["plan_ms_median"] for r in rows],
            "mean_relevant": [r["mean_relevant"] for r in rows],
            "mean_retrieved": [r["mean_retrieved"] for r in rows],
        }
        vrows = [f["validated"]["by_size"][str(n)] for f in per_fold
                 if "validated" in f and str(n) in f["validated"]["by_size"]]
        for head in ("min", "valid"):
            lrows = [f[f"learned_{head}"]["by_size"][str(n)] for f in per_fold
                     if f"learned_{head}" in f and str(n) in f[f"learned_{head}"]["by_size"]]
            if lrows:
                agg[n][f"learned_{head}"] = {
                    "seq_auc": [r["seq_auc"] for r in lrows],
                    "p_at_1": [r["p_at_k"].get("1") for r in lrows],
                    "replay_success": [r["replay_success"] for r in lrows],
                    "plan_ms_median": [r["plan_ms_median"] for r in lrows],
                }
        if vrows:
            agg[n]["validated_seq_auc"] = [r["seq_auc"] for r in vrows]
            agg[n]["validated_replay_success"] = [r["replay_success"] for r in vrows]
            agg[n]["validated_plan_ms_median"] = [r["plan_ms_median"] for r in vrows]
    replay_all = [f["replay_success"] for f in per_fold]
    out = {"dataset": args.dataset, "num_feasible_used": len(data), "per_fold": per_fold, "by_size": agg,
           "replay_success": float(np.mean(replay_all)), "curves": curves}
    vall = [f["validated"]["replay_success"] for f in per_fold if "validated" in f]
    if vall:
        out["validated_replay_success"] = float(np.mean(vall))
    for head in ("min", "valid"):
        lall = [f[f"learned_{head}"]["replay_success"] for f in per_fold if f"learned_{head}" in f]
        if lall:
            out[f"learned_{head}_replay_success"] = float(np.mean(lall))
    if any("validity_state_error" in f for f in per_fold):
        out["validity_state_error"] = [f.get("validity_state_error") for f in per_fold]
        out["validity_fit_seconds"] = [f.get("validity_fit_seconds") for f in per_fold]
    return out


def report(args: Args, res: dict) -> tuple[str, dict]:
    agg = res["by_size"]
    headers = ["parts", "assemblies", "step AUC", "seq AUC", "thesis seq AUC", "P@1", "P@2", "P@3", "P@5", "P@10",
               "top-1 replay", "plan ms (median)"]
    rows = []
    for n, d in agg.items():
        rows.append([n, d["num_assemblies"], C.pm(d["step_auc"]), C.pm(d["seq_auc"]), C.THESIS_SEQ_AUC.get(n),
                     C.pm(d["p_at_k"][1]), C.pm(d["p_at_k"][2]), C.pm(d["p_at_k"][3]), C.pm(d["p_at_k"][5]),
                     C.pm(d["p_at_k"][10]), C.pm(d["replay_success"]), C.pm(d["plan_ms_median"], 1)])
    t_train = [f["train_seconds"] for f in res["per_fold"]]
    md = (f"## Sequence prediction, {len(res['per_fold'])}-fold CV ({args.variant} network, "
          f"{args.lr_schedule} learning rate)\n\n"
          f"{res['num_feasible_used']} feasible assemblies of `{args.dataset}`; threshold {args.threshold}; "
          f"mean ± std over folds. Model-only planner (thesis Algorithm 1).\n\n" + C.md_table(headers, rows) +
          f"\n\nTop-ranked sequence replayed through AssemblySeq-v0 ({args.replay}): success "
          f"{res['replay_success']:.3f} of held-out feasible assemblies. Training {np.mean(t_train):.0f} s per fold.\n")
    if "validated_replay_success" in res:
        # (no AUC here: with pruning every retrieved sequence is valid, so the AUC would be the recall alone)
        vh = ["parts", "top-1 replay (validated)", "plan ms (median)"]
        vr = [[n, C.pm(d.get("validated_replay_success", [])), C.pm(d.get("validated_plan_ms_median", []), 1)]
              for n, d in agg.items()]
        md += ("\n### Validated planner (hybrid: the same network, actions the ValidityTable rejects are pruned)\n\n"
               + C.md_table(vh, vr) + f"\n\nTop-ranked sequence replayed through AssemblySeq-v0: success "
               f"{res['validated_replay_success']:.3f}. The table is the record's (plan times exclude building it: "
               f"5.1 ms median at 7 parts, benchmarks/env_throughput.py).\n")
    if "learned_min_replay_success" in res:
        lh = ["parts", "seq AUC (network + validity)", "P@1", "top-1 replay", "plan ms", "seq AUC (validity alone)",
              "top-1 replay", "plan ms"]
        lr = []
        for n, d in agg.items():
            a, b = d.get("learned_min", {}), d.get("learned_valid", {})
            lr.append([n, C.pm(a.get("seq_auc", [])), C.pm(a.get("p_at_1", [])), C.pm(a.get("replay_success", [])),
                       C.pm(a.get("plan_ms_median", []), 1), C.pm(b.get("seq_auc", [])),
                       C.pm(b.get("replay_success", [])), C.pm(b.get("plan_ms_median", []), 1)])
        err = ", ".join(f"{x:.1e}" for x in res["validity_state_error"])
        md += (f"\n### Learned validity model (model-only; not in the thesis)\n\n"
               f"A `ValidityModel` fitted per fold to the training assemblies' validity tables "
               f"({np.mean(res['validity_fit_seconds']):.0f} s per fold) predicts reachability and pairwise "
               f"collisions from the part poses. Head `min` = min(network, validity) at threshold "
               f"{args.validity_threshold}; head `valid` = the validity model alone. State-validity error on the "
               f"held-out assemblies (every state, every part): {err} per fold.\n\n" + C.md_table(lh, lr) +
               f"\n\nTop-ranked sequence replayed through AssemblySeq-v0: success "
               f"{res['learned_min_replay_success']:.4f} (network + validity), "
               f"{res.get('learned_valid_replay_success', float('nan')):.4f} (validity alone).\n")
    plt = C.plt()
    fig1, ax = plt.subplots(1, len(agg), figsize=(3.2 * len(agg), 3.0), squeeze=False)
    for j, n in enumerate(agg):
        a = ax[0, j]
        for prec, rec in res["curves"].get(n, []):
            a.step(rec, prec, where="post", alpha=0.7)
        a.set_title(f"A{n}: seq AUC {np.mean([x for x in agg[n]['seq_auc'] if x is not None]):.3f}")
        a.set_xlabel("IR recall")
        a.set_ylim(0, 1.02)
        a.set_xlim(0, 1.02)
    ax[0, 0].set_ylabel("IR precision")
    fig1.tight_layout()
    fig2, a2 = plt.subplots(figsize=(6.5, 3.2))
    width = 0.8 / max(len(agg), 1)
    for j, n in enumerate(agg):
        got = [[x for x in agg[n]["p_at_k"][k] if x is not None] for k in range(1, 11)]
        vals = [float(np.mean(v)) if v else np.nan for v in got]
        a2.bar(np.arange(1, 11) + (j - len(agg) / 2) * width, vals, width, label=f"A{n}")
    a2.set_xlabel("k")
    a2.set_ylabel("Precision@k")
    a2.set_ylim(0, 1.05)
    a2.legend(ncol=5, fontsize=8)
    fig2.tight_layout()
    return md, {"pr_curves.png": fig1, "p_at_k.png": fig2}


def main(argv=None) -> int:
    args = C.parse_args(Args, argv, __doc__.split("\n")[0])
    res = run(args)
    if not res["per_fold"]:
        print("no fold results to report")
        return 0
    md, figs = report(args, res)
    C.write_outputs(args.out, args, res, md, figs, C.command_line("benchmarks/sequence_prediction.py", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
