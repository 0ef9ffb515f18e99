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
shared (``agents.fit_feasibility(..., policy=...)``).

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
from pathlib import Path

import numpy as np

from benchmarks import _common as C

THESIS_TABLE_5_2 = {  # ROC AUC on balanced A_5 / A_6 test sets (thesis Table 5.2)
    "set_size[binary, thesis]": (0.96, 0.98),
    "flow[latent, thesis]": (0.85, 0.83),
    "ocsvm[latent, thesis]": (0.74, 0.59),
    "set_size[single, thesis]": (0.61, 0.57),
}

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


def parse_scorer(name: str):
    """``"flow[latent, thesis]"`` -> the FeasibilityConfig changes (``method``, ``vectors``, ``network``, ...)."""
    name = name.strip()
    method, _, rest = name.partition("[")
    opts = [x.strip() for x in rest.rstrip("]").split(",") if x.strip()]
    ch: dict = {"method": method}
    if method in ("flow", "ocsvm"):
        ch["vectors"] = opts[0] if opts else "validity"
        if ch["vectors"] == "latent":
            ch["network"] = opts[1] if len(opts) > 1 else "relational"
    elif method == "set_size":
        ch["set_size"] = {"binary": bool(opts) and opts[0] == "binary"}
        ch["network"] = opts[1] if len(opts) > 1 else "thesis"
    elif method != "validity":
        raise SystemExit(f"--scorers: unknown scorer {name!r}")
    return ch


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


class Components:
    """The networks and validity model of one training set, trained once and cached on disk."""

    def __init__(self, args: Args, records, tag: str) -> None:
        self.args, self.records, self.tag = args, records, tag
        self.dir = Path(args.out) / "models" / tag
        self._cache: dict = {}

    def network(self, variant: str, binary: bool):
        from agents import BCPolicy, TrainConfig, network_config, train_bc

        key = (variant, binary)
        if key not in self._cache:
            path = self.dir / f"{variant}{'_binary' if binary else ''}.pt"
            if path.is_file():
                pol = BCPolicy.load(path)
            else:
                t0 = time.perf_counter()
                a = self.args
                tc = TrainConfig(epochs=a.bc_epochs, seed=a.seed, binary=binary, num_threads=a.threads,
                                 progress=a.progress)
                pol = train_bc(self.records, network=network_config(variant), train=tc, validity=False)
                pol.train_info["wall_seconds"] = time.perf_counter() - t0
                pol.save(path)
                print(f"{self.tag}: trained {variant}{' binary' if binary else ''} in "
                      f"{pol.train_info['wall_seconds']:.0f} s", flush=True)
            self._cache[key] = pol
        return self._cache[key]

    def validity(self):
        from agents import ValidityModelConfig
        from agents.validity_model import ValidityModel, fit_validity_model
        from asp_gym.files import atomic_path

        if "validity" not in self._cache:
            import torch

            from agents.checkpoint import read_plain

            path = self.dir / "validity.pt"
            if path.is_file():
                vm = ValidityModel.from_plain(read_plain(path, "cached validity model (delete it to refit)"))
            else:
                cfg = ValidityModelConfig() if self.args.validity_min_steps is None else \
                    ValidityModelConfig(min_steps=self.args.validity_min_steps)
                feas = [r for r in self.records if r.feasible]
                t0 = time.perf_counter()
                vm = fit_validity_model(feas, cfg, seed=self.args.seed, num_threads=self.args.threads)
                with atomic_path(path) as tmp:
                    torch.save(vm.to_plain(), tmp)
                print(f"{self.tag}: fitted the validity model in {time.perf_counter() - t0:.0f} s", flush=True)
            self._cache["validity"] = vm
        return self._cache["validity"]

    def policy_for(self, changes: dict):
        """A BCPolicy holding what the scorer needs (network and/or validity model)."""
        from agents import BCPolicy, network_config
        from agents.model import GraphAssemblyNetwork

        m, inp = changes["method"], changes.get("vectors")
        needs_net = m == "set_size" or inp == "latent"
        needs_vm = m == "validity" or inp == "validity"
        vm = self.validity() if needs_vm else None
        if needs_net:
            binary = changes.get("set_size", {}).get("binary", False)
            pol = self.network(changes.get("network", "relational"), binary)
            return BCPolicy(pol.model, validity=vm, robot=pol.robot)
        return BCPolicy(GraphAssemblyNetwork(network_config("thesis")), validity=vm, robot=vm.robot)


def fit_scorer(comp: Components, name: str, args: Args):
    """Fit (or load) the scorer ``name`` on ``comp``'s records with the quantile rule."""
    from agents import FeasibilityScorer, fit_feasibility
    from agents.feasibility import FlowConfig

    path = comp.dir / f"scorer_{name.replace(' ', '').replace('[', '_').replace(']', '').replace(',', '_')}.pt"
    if path.is_file():
        return FeasibilityScorer.load(path)
    changes = parse_scorer(name)
    if args.flow_epochs is not None:
        changes["flow"] = FlowConfig(epochs=args.flow_epochs)
    scorer = fit_feasibility(comp.records, policy=comp.policy_for(changes), seed=args.seed,
                             num_threads=args.threads, **changes)
    scorer.save(path)
    return scorer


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
    import experts

    args = C.parse_args(Args, argv, __doc__.splitlines()[0])
    C.setup(args.threads)
    name = C.result_name("feasibility", args.name)
    command = C.command_line("benchmarks.feasibility", argv)
    scorers = _split_names(args.scorers)
    for s in scorers + _split_names(args.wrapper_scorers):
        parse_scorer(s)
    t_start = time.perf_counter()
    train_all = experts.load_dataset(args.train_dataset)
    test_all = [r for path in args.test_datasets for r in experts.load_dataset(path)]
    tests = {n: C.balanced(test_all, n, args.per_class, skip=args.val_per_class) for n in args.test_sizes}
    vals = {n: C.balanced(test_all, n, args.val_per_class) for n in args.train_sizes}
    for n, recs in tests.items():
        if sum(r.feasible for r in recs) < args.per_class or len(recs) < 2 * args.per_class:
            raise SystemExit(f"--test-datasets: fewer than {args.per_class} assemblies per class of size {n} after "
                             f"the {args.val_per_class} validation ones; generate more (see the docstring)")
    results: dict = {"scorers": scorers, "by_train_size": {}, "thesis_table_5_2": THESIS_TABLE_5_2}
    for size in args.train_sizes:
        recs = [r for r in train_all if r.num_parts == size][: args.max_train]
        comp = Components(args, recs, f"train{size}")
        per = {}
        for s in scorers:
            key = {"scorer": s, "train_size": size, "max_train": args.max_train, "per_class": args.per_class,
                   "val_per_class": args.val_per_class, "bc_epochs": args.bc_epochs, "seed": args.seed,
                   "validity_min_steps": args.validity_min_steps, "flow_epochs": args.flow_epochs}

            def job(s=s, comp=comp, size=size):
                t0 = time.perf_counter()
                sc = fit_scorer(comp, s, args)
                res = evaluate_scorer(sc, tests, vals[size])
                res["train_info"] = {k: v for k, v in sc.train_info.items() if k != "flow"}
                if "flow" in sc.train_info:
                    res["train_info"]["flow"] = {k: v for k, v in sc.train_info["flow"].items() if k != "history"}
                if sc.flow is not None and size in tests:
                    parts = sc.log_likelihood_parts([r.assembly for r in tests[size]])
                    res["ll_parts"] = {k: [round(float(x), 4) for x in v] for k, v in parts.items()}
                res["seconds"] = time.perf_counter() - t0
                return res

            per[s] = C.cached_job(args, f"train{size}_{_slug(s)}", key, job)
            if per[s] is None:
                continue
            a = per[s]["by_test_size"]
            print(f"train {size}: {s:28s} AUC " + " ".join(f"{n}:{a[str(n)]['roc_auc']:.3f}" for n in args.test_sizes),
                  flush=True)
        results["by_train_size"][str(size)] = per
        if args.tsne and size == args.train_sizes[0]:
            results["tsne"] = C.cached_job(args, f"tsne_train{size}", {"size": size, "seed": args.seed,
                                                                      "per_class": args.per_class},
                                           lambda comp=comp: _tsne(comp, tests, args.seed))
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
    md, figs = report(results, args)
    C.write_outputs(name, args, _strip_scores(results), md, figs, command)
    return 0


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

    feas_mixed = [r for r in train_all if 3 <= r.num_parts <= 7][: args.wrapper_max_train]
    comp = Components(args, feas_mixed, "train3-7")
    natural = list(experts.load_dataset(args.natural_dataset))[: args.natural_max]
    out = {"natural_dataset": args.natural_dataset, "by_scorer": {}}
    for s in _split_names(args.wrapper_scorers):
        key = {"scorer": s, "max_train": args.wrapper_max_train, "natural_max": args.natural_max,
               "bc_epochs": args.bc_epochs, "seed": args.seed, "validity_min_steps": args.validity_min_steps,
               "flow_epochs": args.flow_epochs}
        out["by_scorer"][s] = C.cached_job(args, f"wrapper_{_slug(s)}", key,
                                           lambda s=s: wrapper_run(fit_scorer(comp, s, args), natural, args.seed))
        w = out["by_scorer"][s]
        if w is None:
            continue
        print(f"wrapper {s}: rejects {w['infeasible_rejected']:.1%} of {w['infeasible']} infeasible, "
              f"{w['feasible_rejected']:.1%} of {w['feasible']} feasible; {w['latency_ms_median']:.2f} ms", flush=True)
    return out


def _tsne(comp: Components, tests: dict[int, list], seed: int) -> dict:
    """2-d t-SNE of the thesis network's latents (fitted on feasible ``comp`` records) of every test set."""
    from sklearn.manifold import TSNE

    from agents.feasibility import latent_vectors

    pol = comp.network("thesis", False)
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


def report(results: dict, args: Args):
    from sklearn.metrics import roc_curve

    pyplot = C.plt()
    scorers = results["scorers"]
    sizes = [str(n) for n in args.test_sizes]
    lines = ["### ROC AUC on balanced test sets (thesis Table 5.2, Fig. 5.7-5.8)", ""]
    for tr, per in results["by_train_size"].items():
        lines += [f"Fitted on {tr}-part assemblies (feasible only, except `binary`); test sets of "
                  f"{args.per_class} feasible + {args.per_class} infeasible assemblies per size:", ""]
        rows = []
        for s in scorers:
            thesis = THESIS_TABLE_5_2.get(s)
            tcol = "-" if thesis is None or tr not in ("5", "6") else f"{thesis[0 if tr == '5' else 1]:.2f}"
            if per.get(s) is None:
                rows.append([f"`{s}`", *["not run" for _ in sizes], tcol])
                continue
            a = per[s]["by_test_size"]
            rows.append([f"`{s}`", *[C.fmt(a[n]["roc_auc"]) + (" (in-size)" if n == tr else "") for n in sizes], tcol])
        lines += [C.md_table(["scorer", *[f"{n} parts" for n in sizes], f"thesis ({tr} parts)"], rows), ""]
    lines += ["### Thresholds: from feasible data only (quantile rule) vs the thesis's mixed validation set", "",
              "In-size test sets; `kept` = feasible assemblies kept, `rejected` = infeasible assemblies rejected.", ""]
    rows = []
    for tr, per in results["by_train_size"].items():
        for s in scorers:
            t = (per.get(s) or {}).get("by_test_size", {}).get(tr)
            if t is None:
                continue
            q, m = t["quantile"], t["mixed"]
            rows.append([tr, f"`{s}`", C.fmt(q["feasible_kept"]), C.fmt(q["infeasible_rejected"]),
                         C.fmt(m["feasible_kept"]), C.fmt(m["infeasible_rejected"])])
    lines += [C.md_table(["train size", "scorer", "quantile: kept", "quantile: rejected", "mixed: kept",
                          "mixed: rejected"], rows), ""]
    bk = results.get("by_kind") or {}
    if bk:
        lines += ["### ROC AUC by kind of infeasibility (in-size test sets)", "",
                  "Each column: the feasible test assemblies against only the infeasible ones of that kind "
                  "(`experts.explain_infeasible` on the stored validity tables): an *ordering conflict* has every "
                  "part reachable but no order completes it; an *unreachable part* has a part no grasp reaches.", ""]
        kinds = sorted({k for v in bk.values() for k in v["infeasible_by_kind"]})
        rows = []
        for tr, v in bk.items():
            for s, a in v["roc_auc"].items():
                rows.append([tr, f"`{s}`", *[C.fmt(a.get(k)) for k in kinds]])
        counts = "; ".join(f"{tr} parts: " + ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in v["infeasible_by_kind"].items())
                           for tr, v in bk.items())
        lines += [C.md_table(["train size", "scorer", *[k.replace("_", " ") for k in kinds]], rows), "",
                  f"Infeasible test assemblies by kind: {counts}.", ""]
    w = results.get("wrapper")
    if w:
        lines += ["### `FeasibilityFilter` on natural episodes (3-7 parts, thresholds from feasible data only)", ""]
        rows = []
        for s, r in w["by_scorer"].items():
            rows.append([f"`{s}`", f"{r['infeasible_rejected']:.1%} of {r['infeasible']}",
                         f"{r['feasible_rejected']:.1%} of {r['feasible']}", f"{r['cpu_ms_mean']:.2f}",
                         f"{r['latency_ms_median']:.2f} / {r['latency_ms_p90']:.2f}", C.fmt(r.get("load_average_1min"), 1)])
        lines += [C.md_table(["scorer", "infeasible rejected", "feasible wrongly rejected",
                              "CPU ms per assembly (one thread)", "wall ms median / p90", "load average"], rows),
                  "", "Scoring time is the process's CPU time per assembly on one torch thread; the wall time "
                  "depends on what else the machine runs (the load average next to it).", ""]
    figs = {}
    # ROC curves, in-size (Fig. 5.7)
    trs = list(results["by_train_size"])
    fig, axes = pyplot.subplots(1, len(trs), figsize=(5.5 * len(trs), 4.5), squeeze=False)
    for ax, tr in zip(axes[0], trs, strict=True):
        for s in scorers:
            t = (results["by_train_size"][tr].get(s) or {}).get("by_test_size", {}).get(tr)
            if t is None:
                continue
            fpr, tpr, _ = roc_curve(t["labels"], t["scores"])
            ax.plot(fpr, tpr, label=f"{s} ({t['roc_auc']:.3f})")
        ax.plot([0, 1], [0, 1], "k:", lw=0.8)
        ax.set(title=f"fitted and tested on {tr} parts", xlabel="false positive rate", ylabel="true positive rate")
        ax.legend(fontsize=6)
    figs["roc.png"] = fig
    # transfer (Fig. 5.8)
    fig, axes = pyplot.subplots(1, len(trs), figsize=(5.5 * len(trs), 4), squeeze=False)
    for ax, tr in zip(axes[0], trs, strict=True):
        width = 0.8 / len(scorers)
        for k, s in enumerate(scorers):
            if results["by_train_size"][tr].get(s) is None:
                continue
            a = results["by_train_size"][tr][s]["by_test_size"]
            ax.bar(np.arange(len(sizes)) + k * width, [a[n]["roc_auc"] for n in sizes], width, label=s)
        ax.set_xticks(np.arange(len(sizes)) + 0.4 - width / 2, [f"{n} parts" for n in sizes])
        ax.set(title=f"fitted on {tr} parts", ylabel="ROC AUC", ylim=(0.4, 1.0))
        ax.legend(fontsize=5)
    figs["transfer.png"] = fig
    # log-likelihood terms (Fig. 5.15)
    flows = [s for s in scorers if s.startswith("flow")]
    tr0 = trs[0]
    flows = [s for s in flows if (results["by_train_size"][tr0].get(s) or {}).get("ll_parts")]
    if flows:
        fig, axes = pyplot.subplots(len(flows), 3, figsize=(12, 3 * len(flows)), squeeze=False)
        for row, s in zip(axes, flows, strict=True):
            res = results["by_train_size"][tr0][s]
            y = np.array(res["by_test_size"][tr0]["labels"], bool)
            for ax, part in zip(row, ("total", "base", "logdet"), strict=True):
                v = np.array(res["ll_parts"][part])
                lo, hi = np.percentile(v, [1, 99])
                bins = np.linspace(lo, hi, 40)
                ax.hist(v[y], bins, alpha=0.6, density=True, label="feasible")
                ax.hist(v[~y], bins, alpha=0.6, density=True, label="infeasible")
                ax.set(title=f"{s}: {part}", xlabel="nats")
            row[0].legend(fontsize=7)
        fig.tight_layout()
        figs["ll_parts.png"] = fig
    lines_not_run = results.get("not_run") or []
    if lines_not_run:
        lines += [f"Not run in this result (time budget of the session): {', '.join(lines_not_run)}.", ""]
    if results.get("tsne"):
        t = results["tsne"]
        xy = np.array(t["xy"])
        fig, axes = pyplot.subplots(1, 2, figsize=(11, 4.5))
        sc = axes[0].scatter(xy[:, 0], xy[:, 1], c=t["size"], s=4, cmap="viridis")
        fig.colorbar(sc, ax=axes[0], label="parts")
        feas = np.array(t["feasible"], bool)
        axes[1].scatter(xy[feas, 0], xy[feas, 1], s=4, label="feasible")
        axes[1].scatter(xy[~feas, 0], xy[~feas, 1], s=4, label="infeasible")
        axes[1].legend()
        axes[0].set_title(f"thesis-network latents (fitted on {tr0} parts) by size")
        axes[1].set_title("by class")
        figs["tsne.png"] = fig
    return "\n".join(lines), figs


if __name__ == "__main__":
    raise SystemExit(main())
