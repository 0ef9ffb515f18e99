"""Knowledge transfer between assembly sizes (thesis Sec. 5.3.2, Fig. 5.4, Fig. 5.5, Table 5.1).

Each size's feasible assemblies are split once (seeded) into a training pool and a test set; all models
are evaluated on the same test sets:

* baseline: trained on the pools of all sizes;
* many-to-one (i): trained on the pools of every size but i, tested on size i;
* one-to-many (i): trained on the pool of size i alone, tested on every other size.

Reported: complete-sequence and step-by-step AUC, P@1/P@2, the many-to-one drop against the baseline
(thesis: 4.6 points on average) and the one-to-many table next to the thesis's Table 5.1. Outputs
``runs/knowledge_transfer/`` (results.json, results.md, many_to_one.png, one_to_many.png).

Each trained model is a job whose result is stored in ``<out>/jobs/<name>.json`` and reused by a later
run with the same settings (an interrupted run resumes; ``--only baseline,all_but_3`` splits the jobs
between processes, ``--report-only`` aggregates).

Run (default budget, about 30 min on 2 cores)::

    .venv/bin/python benchmarks/knowledge_transfer.py --dataset runs/data/default20k
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import _common as C  # benchmarks/ is sys.path[0] when a script here runs
import numpy as np


@dataclass
class Args:
    dataset: str = field(default="runs/data/default20k", metadata={"help": "dataset directory"})
    out: str = field(default="runs/knowledge_transfer", metadata={"help": "output directory"})
    epochs: int = field(default=8, metadata={"help": "max training epochs per model (thesis: 33)"})
    max_assemblies: int | None = field(default=5000, metadata={"help": "feasible records used (0: all)"})
    test_fraction: float = field(default=0.2, metadata={"help": "per-size test share"})
    max_test_per_size: int | None = field(default=200, metadata={"help": "cap on test assemblies per size"})
    sizes: tuple[int, ...] = field(default=(3, 4, 5, 6, 7), metadata={"help": "assembly sizes"})
    one_to_many_sizes: tuple[int, ...] = field(default=(4, 5, 6), metadata={"help": "training sizes (thesis: 4 5 6)"})
    many_to_one: bool = True
    one_to_many: bool = True
    lr_schedule: str = field(default="constant", metadata={"help": "constant (thesis) | cosine"})
    only: str = field(default="", metadata={"help": "comma list of jobs to compute here (baseline, all_but_i, only_i)"})
    report_only: bool = field(default=False, metadata={"help": "only aggregate stored job results"})
    variant: str = field(default="improved", metadata={"help": "original | improved"})
    patience: int | None = 3
    threshold: float = 0.5
    validity: bool = field(default=False, metadata={"help": "also fit the learned validity model on each job's "
                                                            "training records and plan with it (heads min, valid)"})
    validity_threshold: float = field(default=0.05, metadata={"help": "planner threshold with the validity model"})
    validity_min_steps: int = field(default=4000, metadata={"help": "minimum optimiser steps of the validity model"})
    seed: int = 0
    threads: int | None = None
    progress: bool = False


def run(args: Args) -> dict:
    from agents.evaluation import evaluate_records

    C.setup(args.seed, args.threads)
    data = C.load_feasible(args.dataset, args.max_assemblies or None, args.seed, sizes=args.sizes)
    pools, tests = {}, {}
    for n, d in data.by_size().items():
        pool, test = d.split((1 - args.test_fraction, args.test_fraction), seed=args.seed)
        if args.max_test_per_size is not None:
            test = test[: args.max_test_per_size]
        pools[n], tests[n] = pool, test
    sizes = sorted(pools)

    def records(ns):
        return [r for n in ns for r in pools[n]]

    def evaluate(pol, ns, threshold=args.threshold):
        out = {}
        for n in ns:
            rep = evaluate_records(pol, tests[n], threshold=threshold, replay="table",
                                   step_metrics=pol.head == "expert")
            d = rep.by_size.get(n)
            if d:
                out[n] = {"seq_auc": d["seq_auc"], "step_auc": d["step_auc"], "p1": d["p_at_k"].get(1),
                          "p2": d["p_at_k"].get(2), "replay_success": d["replay_success"],
                          "num_assemblies": d["num_assemblies"]}
        return out

    res: dict = {"dataset": args.dataset, "pool_sizes": {n: len(p) for n, p in pools.items()},
                 "test_sizes": {n: len(t) for n, t in tests.items()}, "train_seconds": {}}
    key = {k: getattr(args, k) for k in ("dataset", "epochs", "max_assemblies", "test_fraction", "max_test_per_size",
                                         "sizes", "variant", "patience", "threshold", "seed", "lr_schedule",
                                         "validity", "validity_threshold")}

    def job(name, train_sizes, test_sizes):
        def fn():
            pol = C.train(records(train_sizes), args)
            out = {"train_seconds": pol.train_info["wall_seconds"], "eval": evaluate(pol, test_sizes)}
            if args.validity:
                from agents.planner import BCPolicy
                from agents.validity_model import fit_validity_model

                vm = fit_validity_model(records(train_sizes), seed=args.seed, num_threads=args.threads,
                                        min_steps=args.validity_min_steps)
                out["validity_fit_seconds"] = vm.train_info["train_seconds"]
                for head in ("min", "valid"):
                    out[f"eval_{head}"] = evaluate(BCPolicy(pol.model, validity=vm, head=head), test_sizes,
                                                   args.validity_threshold)
            return out

        out = C.cached_job(args, name, {**key, "train": list(train_sizes), "test": list(test_sizes)}, fn)
        if out is None:
            print(f"{name}: not run in this process", flush=True)
            return None
        res["train_seconds"][name] = out["train_seconds"]
        ev = {int(n): v for n, v in out["eval"].items()}
        print(name, {n: round(v["seq_auc"], 3) for n, v in ev.items()}, flush=True)
        for head in ("min", "valid"):
            if f"eval_{head}" in out:
                res.setdefault(f"validity_{head}", {})[name] = {int(n): v for n, v in out[f"eval_{head}"].items()}
                print(f"{name} (validity model, head {head})",
                      {int(n): round(v["seq_auc"], 3) for n, v in out[f"eval_{head}"].items()}, flush=True)
        return ev

    res["baseline"] = job("baseline", sizes, sizes)
    if args.many_to_one:
        res["many_to_one"] = {}
        for i in sizes:
            ev = job(f"all_but_{i}", [n for n in sizes if n != i], [i])
            if ev is not None:
                res["many_to_one"][i] = ev[i]
    if args.one_to_many:
        res["one_to_many"] = {}
        for i in args.one_to_many_sizes:
            if i not in pools:
                continue
            ev = job(f"only_{i}", [i], sizes)
            if ev is not None:
                res["one_to_many"][i] = ev
    if res.get("many_to_one") and res["baseline"] is not None:
        drops = [res["baseline"][i]["seq_auc"] - res["many_to_one"][i]["seq_auc"] for i in res["many_to_one"]]
        res["many_to_one_mean_drop"] = float(np.mean(drops))
    return res


def report(args: Args, res: dict) -> tuple[str, dict]:
    md = [f"## Knowledge transfer ({args.variant} network, {args.epochs} epochs max)\n",
          f"Pools {res['pool_sizes']}, test sets {res['test_sizes']} (feasible assemblies of `{args.dataset}`).\n"]
    base = res["baseline"]
    figs = {}
    plt = C.plt()
    if res.get("many_to_one") and base is not None:
        rows = []
        for i, d in res["many_to_one"].items():
            b = base[i]
            rows.append([i, b["seq_auc"], d["seq_auc"], b["seq_auc"] - d["seq_auc"], b["step_auc"], d["step_auc"],
                         d["p1"], d["p2"]])
        md.append("### Many-to-one (train on all sizes but i, test on i)\n")
        md.append(C.md_table(["i", "baseline seq AUC", "many-to-one seq AUC", "drop", "baseline step AUC",
                              "many-to-one step AUC", "P@1", "P@2"], rows))
        md.append(f"\nMean drop {100 * res['many_to_one_mean_drop']:.1f} AUC points "
                  f"(thesis: {100 * C.THESIS_MANY_TO_ONE_DROP:.1f}).\n")
        fig, ax = plt.subplots(figsize=(5, 3))
        ks = list(res["many_to_one"])
        ax.bar(np.arange(len(ks)) - 0.2, [base[i]["seq_auc"] for i in ks], 0.4, label="baseline")
        ax.bar(np.arange(len(ks)) + 0.2, [res["many_to_one"][i]["seq_auc"] for i in ks], 0.4, label="many-to-one")
        ax.set_xticks(range(len(ks)), [f"A{i}" for i in ks])
        ax.set_ylabel("complete-sequence AUC")
        ax.set_ylim(0, 1.05)
        ax.legend()
        fig.tight_layout()
        figs["many_to_one.png"] = fig
    if res.get("one_to_many"):
        sizes = sorted({j for d in res["one_to_many"].values() for j in d})

        def with_thesis(metric: str, thesis: dict) -> list:
            """One-to-many rows of ``metric``, the thesis's value in parentheses where it has one."""
            rows = []
            for i, d in res["one_to_many"].items():
                th = thesis.get(i, {})
                rows.append([f"A{i}"] + [f"{d[j][metric]:.2f}" + (f" ({th[j]:.2f})" if j in th else "")
                                         if j in d else "-" for j in sizes])
            return rows

        md.append("### One-to-many: complete-sequence AUC (thesis Table 5.1 in parentheses)\n")
        md.append(C.md_table(["trained on"] + [f"A{j}" for j in sizes],
                             with_thesis("seq_auc", C.THESIS_ONE_TO_MANY_SEQ_AUC)))
        md.append("\n### One-to-many: step-by-step AUC (thesis in parentheses)\n")
        md.append(C.md_table(["trained on"] + [f"A{j}" for j in sizes],
                             with_thesis("step_auc", C.THESIS_ONE_TO_MANY_STEP_AUC)))
        rows = [[f"A{i}"] + [d[j]["p1"] if j in d else None for j in sizes] for i, d in res["one_to_many"].items()]
        md.append("\n### One-to-many: P@1\n")
        md.append(C.md_table(["trained on"] + [f"A{j}" for j in sizes], rows))
        fig, ax = plt.subplots(figsize=(5, 3))
        for i, d in res["one_to_many"].items():
            ax.plot(sizes, [d[j]["seq_auc"] if j in d else np.nan for j in sizes], "o-", label=f"trained on A{i}")
        ax.set_xlabel("test size")
        ax.set_ylabel("complete-sequence AUC")
        ax.set_ylim(0, 1.05)
        ax.legend(fontsize=8)
        fig.tight_layout()
        figs["one_to_many.png"] = fig
    for head, label in (("min", "network + learned validity model (head min)"),
                        ("valid", "learned validity model alone (head valid)")):
        vres = res.get(f"validity_{head}")
        if not vres:
            continue
        sizes = sorted({j for d in vres.values() for j in d})
        rows = [[name] + [f"{d[j]['seq_auc']:.3f} / {d[j]['replay_success']:.3f}" if j in d else "-" for j in sizes]
                for name, d in vres.items()]
        md.append(f"\n### With the {label}, threshold {args.validity_threshold}: seq AUC / top-1 replay\n")
        md.append("Not in the thesis. The validity model is fitted on the same training records as the job's "
                  "network.\n")
        md.append(C.md_table(["job (trained on)"] + [f"A{j}" for j in sizes], rows))
        if "baseline" in vres and any(k.startswith("all_but_") for k in vres):
            drops = [vres["baseline"][int(k[8:])]["seq_auc"] - vres[k][int(k[8:])]["seq_auc"]
                     for k in vres if k.startswith("all_but_")]
            md.append(f"\nMany-to-one mean drop: {100 * float(np.mean(drops)):.2f} AUC points.\n")
    md.append(f"\nTraining wall time [s]: {', '.join(f'{k} {v:.0f}' for k, v in res['train_seconds'].items())}\n")
    return "\n".join(md), figs


def main(argv=None) -> int:
    args = C.parse_args(Args, argv, __doc__.split("\n")[0])
    res = run(args)
    if res["baseline"] is None and not res.get("one_to_many"):
        print("no job results to report")
        return 0
    md, figs = report(args, res)
    C.write_outputs(args.out, args, res, md, figs, C.command_line("benchmarks/knowledge_transfer.py", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
