"""Sequence prediction, baseline setup (thesis Sec. 5.3.1, Fig. 5.3 / A.1).

k-fold cross-validation (k = 4, as in the thesis) over the feasible assemblies of a mixed 3-7 part
dataset. Each evaluated fold's planners are scored per assembly size on the held-out fold: step-by-step
PR AUC (of the network), complete-sequence IR PR AUC and P@1..P@10 of all sequences Algorithm 1 returns,
and the success rate of the top-ranked sequence replayed through ``AssemblySeq-v0`` (``--replay env``)
or the record's validity table (``--replay table``, the env's pure core).

Planners (the result keys name the network variant and the head):

* ``"<variant> network, head network"``: the network alone, model-only (thesis Algorithm 1);
* ``"<variant> network, head network, pruned by the simulator's validity table"`` (``--validated``, on by
  default; not model-only);
* with ``--validity``, a learned validity model fitted per fold to the training assemblies' validity
  tables (not in the thesis): ``"<variant> network + learned validity model (head
  network_min_validity)"`` and ``"learned validity model alone (head validity)"``.

Writes ``benchmarks/results/sequence_prediction[_<name>].json``, ``.md``, ``_pr_curves.png`` and
``_p_at_k.png`` (``--results-dir`` elsewhere, ``--name`` suffixes the name); the fold models
(``<out>/models/fold<i>.pt``, ``fold<i>_validity.pt``) and the per-fold results
(``<out>/folds/fold<i>.json``) stay under ``--out``.

The committed results (fold 0 of the 20k dataset; the thesis network is trained by a separate run whose
fold models ``--models-from`` evaluates)::

    .venv/bin/asp-gym generate runs/data/default20k --num 20000 --workers 2     # once
    .venv/bin/python -m benchmarks.sequence_prediction --dataset runs/data/default20k --max-assemblies 0 \\
        --max-folds 1 --epochs 33 --patience 5 --validity --threads 1 --out runs/sp_relational
    .venv/bin/python -m benchmarks.sequence_prediction --dataset runs/data/default20k --max-assemblies 0 \\
        --max-folds 1 --variant thesis --models-from runs/sp_thesis --threads 1 --out runs/sp_thesis_eval \\
        --name thesis

Each fold's result is stored in ``<out>/folds/fold<i>.json`` (atomically) and reused by a later run with
the same settings, so an interrupted run resumes. On 2 cores, run two single-threaded processes with
``--only-folds 0,2 --threads 1`` and ``--only-folds 1,3 --threads 1``, then ``--report-only``; or
``--backend ray --threads 1``: the folds run concurrently as Ray tasks, on this machine or on a cluster
(``--address``; ``benchmarks/_jobs.py``), with the same results and caches.
``--models-from DIR`` evaluates the fold models ``DIR/models/fold<i>.pt`` of an earlier run (also ones
written before the agents refactor) instead of training them. It refuses a model not trained on this
fold's training split (the test fold must be held out): checkpoints written here record the split; for
older ones the training seed (``--seed`` + fold) and the number of training assemblies are checked.
"""

from __future__ import annotations

import functools
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/sequence_prediction.py: run it from the repository root as "
                     "`python -m benchmarks.sequence_prediction`") from None
from benchmarks import _jobs as J
from benchmarks.sequence_prediction_report import at_size, report

NAME = "sequence_prediction"
CACHE_VERSION = 2
"""Bumped when a fold result's content changes, so older fold caches are recomputed."""

PLANNERS = ("network", "network_validated", "network_min_validity", "validity")
"""Planner ids, in report order (``label`` names them)."""


@dataclass
class Args(J.JobArgs):  # --backend ray runs the folds concurrently as Ray tasks
    dataset: str = field(default="runs/data/default20k", metadata={"help": "dataset directory (asp-gym generate)"})
    out: str = field(default="runs/sequence_prediction",
                     metadata={"help": "directory of the heavy outputs: fold models and per-fold results"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = field(default="", metadata={"help": "suffix of the result files' name (sequence_prediction_<name>), "
                                                    "to commit several configurations side by side"})
    folds: int = field(default=4, metadata={"help": "cross-validation folds (thesis: 4)"})
    max_folds: int | None = field(default=None, metadata={"help": "run only the first N folds"})
    epochs: int = field(default=12, metadata={"help": "max training epochs per fold (thesis: 33)"})
    max_assemblies: int | None = field(default=6000, metadata={"help": "feasible records used (0: all)"})
    variant: str = field(default="relational", metadata={"help": "network variant", "choices": ("thesis", "relational")})
    patience: int | None = field(default=3, metadata={"help": "early-stopping patience (none: never stop early)"})
    validated: bool = field(default=True, metadata={"help": "also plan with the network pruned by the simulator's "
                                                            "validity table (not model-only)"})
    only_folds: str = field(default="", metadata={"help": "comma list: run only these folds (parallel processes)"})
    report_only: bool = field(default=False, metadata={"help": "only aggregate the stored fold results"})
    models_from: str = field(default="", metadata={"help": "evaluate the fold models <dir>/models/fold<i>.pt of an "
                                                           "earlier run instead of training; folds without a stored "
                                                           "model are trained"})
    permute_ids: bool = field(default=False, metadata={"help": "number parts and surfaces by a random permutation "
                                                               "in training and planning (augmentation)"})
    fallback: str = field(default="", metadata={"help": "comma list of fallback thresholds of the validated planner"})
    threshold: float = field(default=0.5, metadata={"help": "planner threshold of head network (thesis: 0.5)"})
    validity: bool = field(default=False, metadata={"help": "also fit a learned validity model per fold and plan "
                                                            "with it (heads network_min_validity and validity)"})
    validity_epochs: int = field(default=10, metadata={"help": "epochs of the validity model"})
    validity_min_steps: int = field(default=4000, metadata={"help": "minimum optimiser steps of the validity model"})
    validity_threshold: float | None = field(default=None, metadata={
        "help": "planner threshold of the two validity heads (none: each head's default, agents.step_scores.HEAD_REGISTRY)"})
    replay: str = field(default="env", metadata={"help": "how the top sequence is replayed", "choices": ("env", "table")})
    seed: int = field(default=0, metadata={"help": "seed of the subset, the folds (kfold) and fold i's training (seed + i)"})
    threads: int | None = field(default=None, metadata={"help": "torch threads"})
    progress: bool = field(default=False, metadata={"help": "progress bars"})


def label(args: Args, planner: str) -> str:
    """The name of a planner in the result JSON and the Markdown: the network variant and the head."""
    net = f"{args.variant} network" + (" (ids permuted)" if args.permute_ids else "")
    return {
        "network": f"{net}, head network",
        "network_validated": f"{net}, head network, pruned by the simulator's validity table",
        "network_min_validity": f"{net} + learned validity model (head network_min_validity)",
        "validity": "learned validity model alone (head validity)",
    }[planner]


def _network(args: Args):
    """The NetworkConfig this run trains (and expects of stored fold models)."""
    from agents import network_config

    nc = network_config(args.variant)
    if args.permute_ids:
        nc = replace(nc, features=replace(nc.features, permute_parts=True, permute_surfaces=True))
    return nc


def _fold_path(args: Args, i: int) -> Path:
    return Path(args.out) / "folds" / f"fold{i}.json"


def _fold_key(args: Args, i: int) -> dict:
    """The settings a stored fold result must match to be reused (with ``--models-from``, also the stored
    checkpoint's size and modification time, so a re-trained model is evaluated again)."""
    keep = ("dataset", "folds", "epochs", "max_assemblies", "variant", "patience", "threshold", "replay", "seed",
            "validated", "models_from", "fallback", "permute_ids", "validity", "validity_epochs",
            "validity_min_steps", "validity_threshold")
    key = {"cache_version": CACHE_VERSION, **{k: getattr(args, k) for k in keep}}
    stored = _stored_model(args.models_from, i) if args.models_from else None
    if stored is not None:
        st = stored.stat()
        key["checkpoint"] = {"path": str(stored), "size": st.st_size, "mtime_ns": st.st_mtime_ns}
    return C.job_key(key)


def _split_key(args: Args, i: int) -> dict:
    """What decides fold ``i``'s training split (stored in new checkpoints, checked by ``--models-from``)."""
    return C.as_plain({"dataset": str(Path(args.dataset).resolve()), "max_assemblies": args.max_assemblies or None,
                       "folds": args.folds, "seed": args.seed, "fold": i})


def _stored_model(run_dir: str, i: int) -> Path | None:
    """Fold ``i``'s checkpoint in an earlier run's output directory (``models/fold<i>.pt``; ``model.pt`` for
    fold 0 of runs that saved only that one), or None."""
    for p in (Path(run_dir) / "models" / f"fold{i}.pt", *([Path(run_dir) / "model.pt"] if i == 0 else [])):
        if p.exists():
            return p
    return None


def _expected_train_assemblies(train, val_fraction: float) -> int:
    """How many assemblies ``agents.train_bc`` trains on from ``train`` after holding out ``val_fraction`` of
    each size for validation (``agents.train.split_assemblies``)."""
    sizes = [r.num_parts for r in train if r.feasible]
    if val_fraction <= 0 or len(sizes) < 2:
        return len(sizes)
    n_val = sum(int(round(val_fraction * sizes.count(n))) for n in set(sizes)) or 1
    return len(sizes) - min(n_val, len(sizes) - 1)


def _load_fold_model(args: Args, i: int, path: Path, train, robot):
    """Fold ``i``'s stored policy, after checking that it is this run's network and was trained on this
    fold's training split (so that the test fold is held out)."""
    from agents import BCPolicy
    from agents.checkpoint import load_checkpoint, same_robot

    pol = BCPolicy.load(path)
    meta = load_checkpoint(path)[1].get("meta", {}) or {}
    info = pol.train_info or {}
    expected = _network(args)
    if pol.config != expected:
        what = pol.config.variant if pol.config.variant != "custom" else f"custom {pol.config.to_dict()}"
        raise SystemExit(f"{path}: holds a {what} network, not the --variant {args.variant} network"
                         + (" with permuted ids" if args.permute_ids else "")
                         + " this run evaluates; pass the variant it was trained with")
    if robot is not None and not same_robot(pol.robot, robot):
        raise SystemExit(f"{path}: trained for robot {pol.robot.name!r}, the dataset is for {robot.name!r}")
    why = None
    if "split" in meta:
        if C.as_plain(meta["split"]) != _split_key(args, i):
            why = f"it records the split {meta['split']}, this run's fold {i} is {_split_key(args, i)}"
    else:  # checkpoints from before the split was recorded: the training seed and the assembly count
        tc = info.get("train_config") or {}
        got = info.get("num_train_assemblies")
        want = _expected_train_assemblies(train, float(tc.get("val_fraction", 0.1)))
        if "seed" in tc and int(tc["seed"]) != args.seed + i:
            why = f"it was trained with seed {tc['seed']}, fold {i} of --seed {args.seed} trains with {args.seed + i}"
        elif got is not None and int(got) != want:
            why = (f"it was trained on {got} assemblies, fold {i}'s training split here gives {want} (after the "
                   f"validation hold-out)")
    if why is not None:
        raise SystemExit(f"{path}: not trained on fold {i} of this run's split: {why}. --dataset, "
                         "--max-assemblies, --folds and --seed must be those of the run that trained it.")
    return pol


def run_fold(args: Args, i: int, train, test, robot) -> dict:
    """Train (or load) and evaluate fold ``i`` (:func:`run` stores the result in ``out/folds/fold{i}.json``)."""
    from agents import evaluate_records

    stored = _stored_model(args.models_from, i) if args.models_from else None
    if stored is not None:
        pol = _load_fold_model(args, i, stored, train, robot)
        info = pol.train_info
        source = str(stored)
        print(f"fold {i}: network from {stored}", flush=True)
    else:
        pol = C.train(train, args, network=_network(args), seed=args.seed + i)
        meta = {"benchmark": NAME, "fold": i, "split": _split_key(args, i)}
        pol.save(Path(args.out) / "models" / f"fold{i}.pt", meta=meta)
        if i == 0:
            pol.save(Path(args.out) / "model.pt", meta=meta)
        info = pol.train_info
        source = "trained"
    tc = info.get("train_config") or {}
    row = {"fold": i, "key": _fold_key(args, i), "network_source": source, "num_train": len(train),
           "num_test": sum(r.feasible for r in test), "parameters": pol.model.num_parameters(),
           "train_seconds": info.get("wall_seconds", info.get("train_seconds")),
           "max_epochs": tc.get("epochs"), "patience": tc.get("patience"), "epochs_run": len(info.get("history", [])),
           "best_epoch": info.get("best_epoch"), "stopped": info.get("stopped"),
           "num_train_samples": info.get("num_train_samples"), "planners": {}}

    def score(pid: str, policy, **kw) -> None:
        import torch

        with torch.random.fork_rng(devices=[]):  # random features (--permute-ids) drawn reproducibly
            torch.manual_seed(args.seed + i)
            rep = evaluate_records(policy, test, replay=args.replay, **kw)
        row["planners"][pid] = {"head": policy.head, "threshold": policy.threshold, **rep.to_dict(),
                                "curves": {str(n): C.downsample_curve(c) for n, c in rep.curves.items()}}
        print(f"fold {i} ({label(args, pid)}, threshold {policy.threshold}): seq AUC macro "
              f"{rep.seq_auc_macro:.3f}, replay {rep.replay_success:.3f}", flush=True)

    net = pol.with_search(head="network", threshold=args.threshold)
    score("network", net)
    if args.validated:
        fb = tuple(float(x) for x in args.fallback.split(",") if x.strip())
        score("network_validated", net.with_search(fallback_thresholds=fb), validate=True, step_metrics=False)
    if args.validity:
        row.update(_validity_results(args, i, pol, train, test, robot, score))
    return row


def _validity_results(args: Args, i: int, pol, train, test, robot, score) -> dict:
    """Fit the learned validity model on the fold's training records; plan with it (both validity heads)."""
    from agents import BCPolicy, ValidityModelConfig
    from agents.metrics import validity_table_errors
    from agents.validity_model import fit_validity_model

    t0 = time.perf_counter()
    vm = fit_validity_model(train, ValidityModelConfig.long_fit(epochs=args.validity_epochs, min_steps=args.validity_min_steps),
                            seed=args.seed + i, robot=robot, num_threads=args.threads, progress=args.progress)
    fit_s = time.perf_counter() - t0
    out = {"validity_fit_seconds": fit_s, "validity_parameters": sum(p.numel() for p in vm.parameters()),
           **{f"validity_{k}": v for k, v in validity_table_errors(
               (vm.predict_table(r.assembly), r.solution.table) for r in test).items()}}
    both = BCPolicy(pol.model, validity=vm, robot=pol.robot, train_info=pol.train_info)
    both.save(Path(args.out) / "models" / f"fold{i}_validity.pt",  # head validity, the default with a validity model
              meta={"benchmark": NAME, "fold": i, "split": _split_key(args, i)})
    for pid in ("network_min_validity", "validity"):
        hp = both.with_search(head=pid) if args.validity_threshold is None else \
            both.with_search(head=pid, threshold=args.validity_threshold)
        score(pid, hp, step_metrics=False)
    print(f"fold {i}: validity model fit {fit_s:.0f} s, per-fact error {out['validity_fact_error']:.2e}, "
          f"state-validity error {out['validity_state_error']:.2e}", flush=True)
    return out


def run(args: Args) -> dict:
    C.setup(args.threads)
    data = C.load_feasible(args.dataset, args.max_assemblies or None, args.seed)
    robot = data.robot
    folds = data.kfold(args.folds, seed=args.seed)
    count = len(folds) if args.max_folds is None else min(args.max_folds, len(folds))
    mine = range(count) if not args.only_folds else [int(x) for x in args.only_folds.split(",")]
    got, todo = {}, {}
    for i in range(count):
        stored = C.read_json(_fold_path(args, i))
        if stored is not None and stored.get("key") == _fold_key(args, i):
            print(f"fold {i}: reusing {_fold_path(args, i)}", flush=True)
            got[i] = stored
        elif i in mine and not args.report_only:
            todo[f"fold {i}"] = functools.partial(run_fold, args, i, *folds[i], robot)

    def store(name: str, row: dict) -> None:  # in this process, as soon as the fold is done
        i = int(row["fold"])
        got[i] = C.as_plain(row)
        C.write_json_atomic(_fold_path(args, i), row)

    J.run_jobs(args, todo, on_result=store)
    per_fold = [got[i] for i in range(count) if i in got]
    if len(per_fold) < count:
        print(f"{count - len(per_fold)} of {count} folds not available yet (run the others, then --report-only)")
    planners: dict[str, dict] = {}
    curves: dict[str, dict] = {}
    for pid in PLANNERS:
        rows = [f["planners"][pid] for f in per_fold if pid in f["planners"]]
        if not rows:
            continue
        sizes = sorted({int(n) for r in rows for n in r["by_size"]})
        by_size = {}
        for n in sizes:
            rs = [r["by_size"][str(n)] for r in rows if str(n) in r["by_size"]]
            by_size[n] = {"num_assemblies": int(sum(r["num_assemblies"] for r in rs)),
                          **{k: [r.get(k) for r in rs] for k in ("seq_auc", "step_auc", "replay_success",
                                                                   "plan_ms_median", "mean_relevant",
                                                                   "mean_retrieved", "no_sequence_rate")},
                          "p_at_k": {k: [r["p_at_k"].get(str(k)) for r in rs] for k in range(1, 11)}}
        planners[label(args, pid)] = {
            "id": pid, "head": rows[0]["head"], "threshold": rows[0]["threshold"],
            "folds": [f["fold"] for f in per_fold if pid in f["planners"]],
            "seq_auc_macro": [r["seq_auc_macro"] for r in rows],
            "step_auc_macro": [r["step_auc_macro"] for r in rows] if pid == "network" else None,
            "replay_success": [r["replay_success"] for r in rows], "by_size": by_size}
        if pid != "network_validated":  # (not plotted: pruned by the table, every retrieved sequence is valid)
            points = max(20, 200 // len(rows))  # at most about 200 points per planner and size, over all folds
            curves[label(args, pid)] = {n: [C.downsample_curve(r["curves"][str(n)], points) for r in rows
                                            if str(n) in r["curves"]] for n in sizes}
    fold_info = [{k: v for k, v in f.items() if k not in ("planners", "key")} for f in per_fold]
    return {"dataset": args.dataset, "num_feasible_used": len(data), "models": _summary(planners, fold_info),
            "num_by_size": {n: len(d) for n, d in data.by_size().items()}, "folds": args.folds,
            "folds_evaluated": [f["fold"] for f in per_fold], "per_fold": fold_info, "planners": planners,
            "curves": curves}


def _summary(planners: dict, per_fold: list) -> list[dict]:
    """One line per planner, means over the evaluated folds (for tables that compare runs)."""
    def mean(values):
        v = [float(x) for x in values if x is not None and not np.isnan(x)]
        return float(np.mean(v)) if v else None

    net = mean([f["parameters"] for f in per_fold])
    vm = mean([f.get("validity_parameters") for f in per_fold])
    params = {"network": net, "network_validated": net, "validity": vm,
              "network_min_validity": None if net is None or vm is None else net + vm}
    return [{"label": name, "id": p["id"], "head": p["head"], "threshold": p["threshold"],
             "parameters": None if params[p["id"]] is None else int(params[p["id"]]),
             "seq_auc_macro": mean(p["seq_auc_macro"]), "replay_success": mean(p["replay_success"]),
             "seq_auc_by_size": {n: mean(d["seq_auc"]) for n, d in p["by_size"].items()},
             "plan_ms_median_7": mean(at_size(p["by_size"], 7).get("plan_ms_median", []))}
            for name, p in planners.items()]


def main(argv=None) -> int:
    C.run_benchmark("benchmarks.sequence_prediction", Args, argv, __doc__.split("\n")[0], run, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
