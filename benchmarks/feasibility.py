"""Feasibility prediction (thesis Sec. 5.4): every scorer's ROC AUC on balanced test sets, transfer across
sizes, the flow's log-likelihood terms, t-SNE of the latents, and the ``FeasibilityFilter`` on natural
episodes.

Scorers are fitted per training size (``--train-sizes``, default 5 and 6 as in thesis Table 5.2) on that
size's records of ``--train-dataset`` (feasible ones only, except the binary set-size baseline), with the
threshold from held-out feasible records (the ``"quantile"`` rule). They are tested on balanced sets of
``--per-class`` feasible + ``--per-class`` infeasible assemblies per size of ``--test-datasets`` (thesis Fig.
5.7, 5.8: the diagonal is in-size, the rest is transfer), and the thesis's rule (the threshold with the best
balanced accuracy on a mixed validation set, drawn from the test dataset disjoint from the test sets) is
reported next to the quantile rule. The networks each scorer needs are trained once per training size and
shared and cached (:mod:`benchmarks.feasibility_models`; the report is :mod:`benchmarks.feasibility_report`).

The wrapper part fits the wrapper scorers (``--wrapper-scorers``) on feasible 3-7-part records and runs
``asp_gym.wrappers.FeasibilityFilter`` over every assembly of ``--natural-dataset`` (the generator's natural
mix), reporting the share of infeasible episodes rejected, of feasible ones wrongly rejected, and the scoring
latency per assembly on one core.

Data (the committed result)::

    asp-gym generate runs/data/default20k --num 20000 --workers 2
    for n in 3 5 6 7; do asp-gym generate runs/data/feas_test$n --num 1300 --min-parts $n --max-parts $n \
        --infeasible-fraction 0.5 --seed 1$n --workers 2; done
    asp-gym generate runs/data/natural2k --num 2000 --infeasible-fraction none --seed 2 --workers 2
    .venv/bin/python -m benchmarks.feasibility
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
    raise SystemExit("benchmarks/feasibility.py: run it from the repository root as "
                     "`python -m benchmarks.feasibility`") from None
from benchmarks.feasibility_models import TrainingSet, parse_scorer
from benchmarks.feasibility_report import THESIS_TABLE_5_2, figures, markdown

DEFAULT_SCORERS = ("validity,flow[validity],ocsvm[validity],flow[latent, relational],ocsvm[latent, relational],"
                   "flow[latent, thesis],ocsvm[latent, thesis],set_size[single, thesis],set_size[binary, thesis],"
                   "set_size[single, relational],set_size[binary, relational]")


@dataclass
class Args:
    train_dataset: str = field(default="runs/data/default20k", metadata={"help": "records to fit on"})
    test_datasets: tuple[str, ...] = field(
        default=("runs/data/feas_test3", "runs/data/feas_test5", "runs/data/feas_test6", "runs/data/feas_test7"),
        metadata={"help": "datasets holding the balanced test sets and the mixed validation records"})
    natural_dataset: str = field(default="runs/data/natural2k", metadata={"help": "natural-mix episodes for "
                                                                                 "the wrapper"})
    out: str = field(default="runs/feasibility", metadata={"help": "directory of trained models and job caches"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = field(default="", metadata={"help": "suffix of the result file name (feasibility_<name>)"})
    scorers: str = field(default=DEFAULT_SCORERS, metadata={"help": "comma list of scorer names"})
    train_sizes: tuple[int, ...] = field(default=(5, 6), metadata={"help": "sizes to fit scorers on"})
    test_sizes: tuple[int, ...] = field(default=(3, 5, 6, 7), metadata={"help": "sizes of the test sets"})
    max_train: int = field(default=2500, metadata={"help": "training records per training size"})
    per_class: int = field(default=500, metadata={"help": "test assemblies per class and size"})
    val_per_class: int = field(default=100, metadata={"help": "mixed validation assemblies per class (thesis "
                                                              "rule only)"})
    bc_epochs: int = field(default=12, metadata={"help": "epochs of each network's behaviour cloning"})
    validity_min_steps: int | None = field(default=None, metadata={"help": "smoke tests only: fewer optimiser "
                                                                           "steps of the validity model"})
    flow_epochs: int | None = field(default=None, metadata={"help": "smoke tests only: cap on flow epochs"})
    wrapper_scorers: str = field(default="validity,flow[validity]",
                                 metadata={"help": "comma list of scorers run in the wrapper (empty: skip)"})
    wrapper_max_train: int = field(default=4000, metadata={"help": "3-7-part training records of the wrapper "
                                                                   "scorers"})
    natural_max: int | None = field(default=None, metadata={"help": "cap on natural episodes"})
    tsne: bool = field(default=True, metadata={"help": "compute the t-SNE figure"})
    only: str = field(default="", metadata={"help": "comma list of job names this process computes (the others "
                                                    "are reused when cached, else left out); to share the jobs "
                                                    "between processes. Results are written when all are done"})
    allow_missing: bool = field(default=False, metadata={"help": "write the results even when some jobs were "
                                                                 "left out (they are listed as not run)"})
    seed: int = 0
    threads: int | None = field(default=1, metadata={"help": "torch threads (1 = one core)"})
    progress: bool = False


def _slug(name: str) -> str:
    """A scorer's name as part of a job name (no spaces or commas: ``--only`` takes a comma list)."""
    return name.replace(" ", "").replace(",", "+")


def _split_names(text: str) -> list[str]:
    """Split a comma list of scorer names whose brackets hold commas too."""
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += ch == "["
        depth -= ch == "]"
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    if cur.strip():
        out.append(cur.strip())
    return out


def evaluate_scorer(scorer, tests: dict[int, list], val: list) -> dict:
    """AUC and threshold rates of ``scorer`` on every test set, with the quantile rule and the thesis's."""
    from agents.feasibility import balanced_threshold, rates
    from agents.metrics import roc_auc

    vs = scorer.scores([r.assembly for r in val])
    vy = np.array([r.feasible for r in val])
    thesis_t = balanced_threshold(vs, vy)
    out = {"threshold_quantile": scorer.threshold, "threshold_mixed": thesis_t,
           "val_roc_auc": roc_auc(vy.astype(int), vs), "by_test_size": {}}
    for size, recs in tests.items():
        y = np.array([r.feasible for r in recs])
        s = scorer.scores([r.assembly for r in recs])
        out["by_test_size"][str(size)] = {
            "n": len(recs), "roc_auc": roc_auc(y.astype(int), s),
            "quantile": rates(s, y, scorer.threshold), "mixed": rates(s, y, thesis_t),
            "scores": [round(float(x), 5) for x in s], "labels": [int(v) for v in y]}
    return out


def wrapper_run(scorer, natural: list, seed: int) -> dict:
    """Run ``FeasibilityFilter(on_reject="terminate")`` over every natural assembly; latency on one core."""
    import gymnasium as gym

    import asp_gym  # noqa: F401  (registers the env)
    from asp_gym.wrappers import FeasibilityFilter

    env = FeasibilityFilter(gym.make("AssemblySeq-v0"), scorer, on_reject="terminate")
    rejected_f = rejected_i = nf = ni = 0
    lat, cpu = [], []
    scorer(natural[0].assembly)  # warm-up
    for k, r in enumerate(natural):
        t0, c0 = time.perf_counter(), time.process_time()
        scorer(r.assembly)
        lat.append(1000 * (time.perf_counter() - t0))
        cpu.append(1000 * (time.process_time() - c0))
        _, info = env.reset(seed=seed + k, options={"assembly": r.assembly})
        rej = bool(info.get("rejected", False))
        if r.feasible:
            nf += 1
            rejected_f += rej
        else:
            ni += 1
            rejected_i += rej
    stats = env.stats() if hasattr(env, "stats") else {}
    env.close()
    return {"episodes": len(natural), "feasible": nf, "infeasible": ni,
            "infeasible_rejected": rejected_i / max(ni, 1), "feasible_rejected": rejected_f / max(nf, 1),
            "latency_ms_median": float(np.median(lat)), "latency_ms_p90": float(np.percentile(lat, 90)),
            "cpu_ms_mean": float(np.mean(cpu)), "load_average_1min": _load_average(),
            "threshold": scorer.threshold, "wrapper_stats": stats}


def _load_average() -> float | None:
    import os

    try:
        return float(os.getloadavg()[0])
    except OSError:
        return None


def main(argv=None) -> int:
    args = C.parse_args(Args, argv, __doc__.splitlines()[0])
    C.setup(args.threads)
    name = C.result_name("feasibility", args.name)
    command = C.command_line("benchmarks.feasibility", argv)
    scorers = _split_names(args.scorers)
    for s in scorers + _split_names(args.wrapper_scorers):
        parse_scorer(s)
    t_start = time.perf_counter()
    train_all, tests, vals = _load_sets(args)
    results: dict = {"scorers": scorers, "by_train_size": {}, "thesis_table_5_2": THESIS_TABLE_5_2}
    for size in args.train_sizes:
        data = _training_set(args, train_all, size, size, args.max_train)
        results["by_train_size"][str(size)] = {s: _scorer_result(args, data, s, size, tests, vals[size])
                                               for s in scorers}
        if args.tsne and size == args.train_sizes[0]:
            key = {"size": size, "seed": args.seed, "per_class": args.per_class, "max_train": args.max_train,
                   "bc_epochs": args.bc_epochs, **_datasets(args)}
            results["tsne"] = C.cached_job(args, f"tsne_train{size}", key, lambda data=data: _tsne(data, tests, args.seed))
    if _split_names(args.wrapper_scorers):
        results["wrapper"] = _wrapper_part(args, train_all)
    results["wall_seconds"] = time.perf_counter() - t_start
    missing = [f"train{n}:{s}" for n, per in results["by_train_size"].items() for s, r in per.items() if r is None]
    missing += [f"wrapper:{s}" for s, r in results.get("wrapper", {}).get("by_scorer", {}).items() if r is None]
    if missing and not args.allow_missing:
        print(f"partial run (--only): {len(missing)} jobs left to other processes: {', '.join(missing)}; "
              "rerun without --only to write the results")
        return 0
    results["not_run"] = missing
    results["by_kind"] = auc_by_kind(results, tests)
    C.write_outputs(name, args, _strip_scores(results), markdown(results, args), figures(results, args), command)
    return 0


def _load_sets(args: Args) -> tuple[list, dict[int, list], dict[int, list]]:
    """The training records, the balanced test sets per test size and the mixed validation sets per
    training size (drawn from the test datasets, disjoint from the test sets)."""
    import experts

    train_all = experts.load_dataset(args.train_dataset)
    test_all = [r for path in args.test_datasets for r in experts.load_dataset(path)]
    tests = {n: C.balanced(test_all, n, args.per_class, skip=args.val_per_class) for n in args.test_sizes}
    vals = {n: C.balanced(test_all, n, args.val_per_class) for n in args.train_sizes}
    for n, recs in tests.items():
        if sum(r.feasible for r in recs) < args.per_class or len(recs) < 2 * args.per_class:
            raise SystemExit(f"--test-datasets: fewer than {args.per_class} assemblies per class of size {n} after "
                             f"the {args.val_per_class} validation ones; generate more (see the docstring)")
    return train_all, tests, vals


def _datasets(args: Args) -> dict:
    """The datasets a scorer's evaluation reads (part of its job key)."""
    return {"train_dataset": args.train_dataset, "test_datasets": list(args.test_datasets)}


def _training_set(args: Args, train_all, lo: int, hi: int, cap: int) -> TrainingSet:
    """The first ``cap`` records of ``lo``-``hi`` parts of the training dataset, with their model cache."""
    recs = [r for r in train_all if lo <= r.num_parts <= hi][:cap]
    tag = f"train{lo}" if lo == hi else f"train{lo}-{hi}"
    return TrainingSet(args, recs, tag, {"dataset": args.train_dataset, "sizes": [lo, hi], "max_train": cap})


def _scorer_result(args: Args, data: TrainingSet, s: str, size: int, tests: dict[int, list], val: list) -> dict | None:
    """The cached job of scorer ``s`` fitted on ``data``: its evaluation on every test set (None when
    ``--only`` leaves it to another process)."""
    key = {"scorer": s, "train_size": size, "max_train": args.max_train, "per_class": args.per_class,
           "val_per_class": args.val_per_class, "bc_epochs": args.bc_epochs, "seed": args.seed,
           "validity_min_steps": args.validity_min_steps, "flow_epochs": args.flow_epochs, **_datasets(args)}

    def job():
        t0 = time.perf_counter()
        sc = data.scorer(s)
        res = evaluate_scorer(sc, tests, val)
        res["train_info"] = {k: v for k, v in sc.train_info.items() if k != "flow"}
        if "flow" in sc.train_info:
            res["train_info"]["flow"] = {k: v for k, v in sc.train_info["flow"].items() if k != "history"}
        if sc.flow is not None and size in tests:
            parts = sc.log_likelihood_parts([r.assembly for r in tests[size]])
            res["ll_parts"] = {k: [round(float(x), 4) for x in v] for k, v in parts.items()}
        res["seconds"] = time.perf_counter() - t0
        return res

    res = C.cached_job(args, f"train{size}_{_slug(s)}", key, job)
    if res is not None:
        a = res["by_test_size"]
        print(f"train {size}: {s:28s} AUC " + " ".join(f"{n}:{a[str(n)]['roc_auc']:.3f}" for n in args.test_sizes),
              flush=True)
    return res


def auc_by_kind(results: dict, tests: dict[int, list]) -> dict:
    """In-size ROC AUC of every scorer against each kind of infeasibility separately: the feasible test
    assemblies against only the infeasible ones of that kind."""
    from agents.metrics import roc_auc_per_kind
    from experts import infeasibility_kinds

    out: dict = {}
    for tr, per in results["by_train_size"].items():
        recs = tests.get(int(tr))
        if not recs:
            continue
        kinds = infeasibility_kinds(recs)
        counts = {k: int((kinds == k).sum()) for k in sorted(set(kinds.tolist())) if k != "feasible"}
        out[tr] = {"infeasible_by_kind": counts, "roc_auc": {}}
        for s, res in per.items():
            t = (res or {}).get("by_test_size", {}).get(tr)
            if t is not None:
                out[tr]["roc_auc"][s] = roc_auc_per_kind(t["scores"], t["labels"], kinds)
    return out


def _wrapper_part(args: Args, train_all) -> dict:
    import experts

    data = _training_set(args, train_all, 3, 7, args.wrapper_max_train)
    natural = list(experts.load_dataset(args.natural_dataset))[: args.natural_max]
    out = {"natural_dataset": args.natural_dataset, "by_scorer": {}}
    for s in _split_names(args.wrapper_scorers):
        key = {"scorer": s, "max_train": args.wrapper_max_train, "natural_max": args.natural_max,
               "bc_epochs": args.bc_epochs, "seed": args.seed, "validity_min_steps": args.validity_min_steps,
               "flow_epochs": args.flow_epochs, "train_dataset": args.train_dataset,
               "natural_dataset": args.natural_dataset}
        out["by_scorer"][s] = C.cached_job(args, f"wrapper_{_slug(s)}", key,
                                           lambda s=s: wrapper_run(data.scorer(s), natural, args.seed))
        w = out["by_scorer"][s]
        if w is None:
            continue
        print(f"wrapper {s}: rejects {w['infeasible_rejected']:.1%} of {w['infeasible']} infeasible, "
              f"{w['feasible_rejected']:.1%} of {w['feasible']} feasible; {w['latency_ms_median']:.2f} ms", flush=True)
    return out


def _tsne(data: TrainingSet, tests: dict[int, list], seed: int) -> dict:
    """2-d t-SNE of the thesis network's latents (fitted on ``data``'s feasible records) of every test set."""
    from sklearn.manifold import TSNE

    from agents.feasibility import latent_vectors

    pol = data.network("thesis", False)
    recs = [r for n in sorted(tests) for r in tests[n]]
    x = latent_vectors(pol.model, [r.assembly for r in recs], pol.robot)
    y2 = TSNE(n_components=2, random_state=seed, init="pca", perplexity=min(30.0, (len(x) - 1) / 3)).fit_transform(x)
    return {"xy": [[round(float(a), 3), round(float(b), 3)] for a, b in y2],
            "size": [r.num_parts for r in recs], "feasible": [int(r.feasible) for r in recs]}


def _strip_scores(results: dict) -> dict:
    """The result file keeps the AUCs and rates; per-assembly scores stay in the job caches."""
    import copy

    r = copy.deepcopy(results)
    for per in r["by_train_size"].values():
        for res in per.values():
            if res is None:
                continue
            res.pop("ll_parts", None)
            for t in res["by_test_size"].values():
                t.pop("scores", None)
                t.pop("labels", None)
    r.pop("tsne", None)
    return r


if __name__ == "__main__":
    raise SystemExit(main())
