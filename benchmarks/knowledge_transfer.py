"""Knowledge transfer between assembly sizes (thesis Sec. 5.3.2, Fig. 5.4, Fig. 5.5, Table 5.1).

Each size's feasible assemblies are split once (seeded) into a training pool and a test set; all models
are evaluated on the same test sets:

* baseline: trained on the pools of all sizes;
* many-to-one (i): trained on the pools of every size but i, tested on size i;
* one-to-many (i): trained on the pool of size i alone, tested on every other size.

Reported per planner (the result keys name the network variant and the head: ``"<variant> network, head
network"``, and with ``--validity`` ``"<variant> network + learned validity model (head
network_min_validity)"`` and ``"learned validity model alone (head validity)"``, the validity model
fitted on each job's training records; not in the thesis): complete-sequence and step-by-step AUC,
P@1/P@2, top-1 replay through the record's validity table, the many-to-one drop against the baseline
(thesis: ``_common.THESIS_MANY_TO_ONE_DROP``) and the one-to-many table next to the thesis's Table 5.1.

Writes ``benchmarks/results/knowledge_transfer[_<name>].json``, ``.md``, ``_many_to_one.png`` and
``_one_to_many.png`` (``--results-dir`` elsewhere, ``--name`` suffixes the name). Each trained model is a
job whose result is stored in ``<out>/jobs/<name>.json`` and reused by a later run with the same settings
(an interrupted run resumes; ``--only baseline,all_but_3`` splits the jobs between processes,
``--report-only`` aggregates; ``--backend ray`` runs them concurrently as Ray tasks, ``benchmarks/_jobs.py``).

Run (the default budget)::

    .venv/bin/python -m benchmarks.knowledge_transfer --dataset runs/data/default20k --validity --threads 1
"""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass, field

import numpy as np

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/knowledge_transfer.py: run it from the repository root as "
                     "`python -m benchmarks.knowledge_transfer`") from None
from benchmarks import _jobs as J

CACHE_VERSION = 2
"""Bumped when a job result's content changes, so older job caches are recomputed."""
HEADS = ("network", "network_min_validity", "validity")
"""Planner heads, in report order."""


@dataclass
class Args(J.JobArgs):  # --backend ray runs the jobs concurrently as Ray tasks
    dataset: str = field(default="runs/data/default20k", metadata={"help": "dataset directory"})
    out: str = field(default="runs/knowledge_transfer", metadata={"help": "directory of the per-job results"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = field(default="", metadata={"help": "suffix of the result files' name (knowledge_transfer_<name>), "
                                                    "to commit several configurations side by side"})
    epochs: int = field(default=8, metadata={"help": "max training epochs per model (thesis: 33)"})
    max_assemblies: int | None = field(default=5000, metadata={"help": "feasible records used (0: all)"})
    test_fraction: float = field(default=0.2, metadata={"help": "per-size test share"})
    max_test_per_size: int | None = field(default=200, metadata={"help": "cap on test assemblies per size"})
    sizes: tuple[int, ...] = field(default=(3, 4, 5, 6, 7), metadata={"help": "assembly sizes"})
    one_to_many_sizes: tuple[int, ...] = field(default=(4, 5, 6), metadata={"help": "training sizes (thesis: 4 5 6)"})
    many_to_one: bool = field(default=True, metadata={"help": "run the many-to-one jobs"})
    one_to_many: bool = field(default=True, metadata={"help": "run the one-to-many jobs"})
    only: str = field(default="", metadata={"help": "comma list of jobs to compute here (baseline, all_but_i, only_i)"})
    report_only: bool = field(default=False, metadata={"help": "only aggregate stored job results"})
    variant: str = field(default="relational", metadata={"help": "network variant", "choices": ("thesis", "relational")})
    patience: int | None = field(default=3, metadata={"help": "early-stopping patience (none: never stop early)"})
    threshold: float = field(default=0.5, metadata={"help": "planner threshold of head network (thesis: 0.5)"})
    validity: bool = field(default=False, metadata={"help": "also fit the learned validity model on each job's "
                                                            "training records and plan with it (heads "
                                                            "network_min_validity and validity)"})
    validity_epochs: int = field(default=10, metadata={"help": "epochs of the validity model"})
    validity_min_steps: int = field(default=4000, metadata={"help": "minimum optimiser steps of the validity model"})
    validity_threshold: float | None = field(default=None, metadata={
        "help": "planner threshold of the two validity heads (none: each head's default, agents.step_scores.HEAD_REGISTRY)"})
    seed: int = field(default=0, metadata={"help": "seed of the subset, the splits and the training"})
    threads: int | None = field(default=None, metadata={"help": "torch threads"})
    progress: bool = field(default=False, metadata={"help": "progress bars"})


def label(args: Args, head: str) -> str:
    """The name of a planner in the result JSON and the Markdown: the network variant and the head."""
    return {"network": f"{args.variant} network, head network",
            "network_min_validity": f"{args.variant} network + learned validity model (head network_min_validity)",
            "validity": "learned validity model alone (head validity)"}[head]


def run(args: Args) -> dict:
    """Every job (computed, or reused from ``--out``) and its results gathered per planner."""
    C.setup(args.threads)
    data = C.load_feasible(args.dataset, args.max_assemblies or None, args.seed, sizes=args.sizes)
    pools, tests = {}, {}
    for n, d in data.by_size().items():
        pool, test = d.split((1 - args.test_fraction, args.test_fraction), seed=args.seed)
        if args.max_test_per_size is not None:
            test = test[: args.max_test_per_size]
        pools[n], tests[n] = pool, test
    sizes = sorted(pools)
    res: dict = {"dataset": args.dataset, "num_feasible_used": len(data), "pool_sizes": {n: len(p) for n, p in pools.items()},
                 "test_sizes": {n: len(t) for n, t in tests.items()}, "jobs": {}, "planners": {}}
    key = {"cache_version": CACHE_VERSION,
           **{k: getattr(args, k) for k in ("dataset", "epochs", "max_assemblies", "test_fraction", "max_test_per_size",
                                            "sizes", "variant", "patience", "threshold", "seed", "validity",
                                            "validity_epochs", "validity_min_steps", "validity_threshold")}}
    jobs = [("baseline", sizes, sizes)]
    if args.many_to_one:
        jobs += [(f"all_but_{i}", [n for n in sizes if n != i], [i]) for i in sizes]
    if args.one_to_many:
        jobs += [(f"only_{i}", [i], sizes) for i in args.one_to_many_sizes if i in pools]
    outs = J.cached_jobs(args, [J.Job(name, {**key, "train": list(train_sizes), "test": list(test_sizes)},
                                      functools.partial(_job, args, data, pools, tests, train_sizes, test_sizes))
                                for name, train_sizes, test_sizes in jobs])
    for name, train_sizes, _ in jobs:
        _collect(args, res, name, train_sizes, outs[name])
    _aggregate(args, res, sizes)
    return res


def _records(data, pools: dict, sizes):
    """The training pools of ``sizes`` as one Dataset (so that training knows the dataset's robot)."""
    import experts

    return experts.Dataset([r for n in sizes for r in pools[n]], data.path, data.manifest)


def _evaluate(pol, tests: dict, sizes) -> dict:
    """Per size of ``sizes``: the planner ``pol``'s AUCs, P@1/P@2 and top-1 replay on that size's test set."""
    from agents import evaluate_records

    out = {}
    for n in sizes:
        rep = evaluate_records(pol, tests[n], replay="table", step_metrics=pol.head == "network")
        d = rep.by_size.get(n)
        if d:
            out[n] = {"seq_auc": d["seq_auc"], "step_auc": d["step_auc"], "p1": d["p_at_k"].get(1),
                      "p2": d["p_at_k"].get(2), "replay_success": d["replay_success"],
                      "num_assemblies": d["num_assemblies"]}
    return out


def _job(args: Args, data, pools: dict, tests: dict, train_sizes, test_sizes) -> dict:
    """One job: a network trained on the pools of ``train_sizes`` (with ``--validity`` also a validity model),
    each planner evaluated on the test sets of ``test_sizes``."""
    from agents import BCPolicy, ValidityModelConfig
    from agents.validity_model import fit_validity_model

    train = _records(data, pools, train_sizes)
    pol = C.train(train, args)
    net = pol.with_search(head="network", threshold=args.threshold)
    info = pol.train_info
    out = {"train_seconds": info["wall_seconds"], "epochs_run": len(info["history"]),
           "parameters": pol.model.num_parameters(), "num_train": len(train),
           "eval": {"network": _evaluate(net, tests, test_sizes)}, "thresholds": {"network": net.threshold}}
    if args.validity:
        vm = fit_validity_model(train, ValidityModelConfig.long_fit(epochs=args.validity_epochs,
                                                           min_steps=args.validity_min_steps),
                                seed=args.seed, robot=train.robot, num_threads=args.threads,
                                progress=args.progress)
        out["validity_fit_seconds"] = vm.train_info["prepare_seconds"] + vm.train_info["train_seconds"]
        both = BCPolicy(pol.model, validity=vm, robot=pol.robot)
        for head in ("network_min_validity", "validity"):
            hp = both.with_search(head=head) if args.validity_threshold is None else \
                both.with_search(head=head, threshold=args.validity_threshold)
            out["eval"][head] = _evaluate(hp, tests, test_sizes)
            out["thresholds"][head] = hp.threshold
    return out


def _collect(args: Args, res: dict, name: str, train_sizes, out: dict | None) -> None:
    """File job ``name``'s result ``out`` (None: not run in this process) into ``res``: its training facts
    under ``jobs``, its evaluations under each planner."""
    if out is None:
        print(f"{name}: not run in this process", flush=True)
        return
    res["jobs"][name] = {k: out[k] for k in ("train_seconds", "epochs_run", "parameters", "num_train",
                                             "validity_fit_seconds") if k in out}
    res["jobs"][name]["train_sizes"] = list(train_sizes)
    for head, ev in out["eval"].items():
        p = res["planners"].setdefault(label(args, head), {"id": head, "threshold": out["thresholds"][head],
                                                           "jobs": {}})
        p["jobs"][name] = {int(n): v for n, v in ev.items()}
        print(f"{name} ({label(args, head)})", {int(n): round(v["seq_auc"], 3) for n, v in ev.items()}, flush=True)


def _aggregate(args: Args, res: dict, sizes: list[int]) -> None:
    """Per planner: the many-to-one results and their mean drop against the baseline, the one-to-many rows;
    the planners put in :data:`HEADS` order."""
    for p in res["planners"].values():
        base = p["jobs"].get("baseline")
        if args.many_to_one:
            p["many_to_one"] = {i: p["jobs"][f"all_but_{i}"][i] for i in sizes
                                if i in p["jobs"].get(f"all_but_{i}", {})}
            if base is not None and p["many_to_one"]:
                p["many_to_one_mean_drop"] = float(np.mean([base[i]["seq_auc"] - d["seq_auc"]
                                                            for i, d in p["many_to_one"].items() if i in base]))
        if args.one_to_many:
            p["one_to_many"] = {i: p["jobs"][f"only_{i}"] for i in args.one_to_many_sizes if f"only_{i}" in p["jobs"]}
    res["planners"] = {label(args, h): res["planners"][label(args, h)] for h in HEADS
                       if label(args, h) in res["planners"]}


def _describe(args: Args, res: dict) -> str:
    jobs = res["jobs"]
    params = next((j["parameters"] for j in jobs.values()), None)
    text = (f"Each size's feasible assemblies of `{args.dataset}`"
            + (f" ({res['num_feasible_used']} used: a seeded size-stratified subset of at most {args.max_assemblies})"
               if args.max_assemblies else "")
            + f" are split once (seed {args.seed}) into a training pool and a test set ({args.test_fraction:g} of "
            f"each size" + (f", at most {args.max_test_per_size}" if args.max_test_per_size else "") + "): "
            f"pools {_sizes(res['pool_sizes'])}, test sets {_sizes(res['test_sizes'])}. Jobs (each trains one "
            f"network): {', '.join(f'`{k}`' for k in jobs)} (baseline: all pools; `all_but_i`: every pool but "
            f"size i, tested on size i; `only_i`: the pool of size i alone, tested on every size). Network: the "
            f"{args.variant} network" + (f" ({params:,} parameters)" if params else "") +
            f", at most {_n(args.epochs, 'epoch')} per job (early-stopping patience {args.patience}; epochs run: "
            + ", ".join(f"{k} {j['epochs_run']}" for k, j in jobs.items()) + "). ")
    if args.validity:
        text += (f"Learned validity model: fitted per job to the same training records "
                 f"({_n(args.validity_epochs, 'epoch')}, at least {args.validity_min_steps} optimiser steps). ")
    text += ("Planner: Algorithm 1, every complete sequence returned; the top-ranked sequence is replayed through "
             "the record's validity table (the env's pure core).")
    return text


def _n(k, word: str) -> str:
    return f"{k} {word}" + ("" if k == 1 else "s")


def _auc(x) -> str:
    return C.fmt(x) + C.perfect_mark(x)


def _sizes(d: dict) -> str:
    return ", ".join(f"A{n}: {c}" for n, c in d.items())


def report(args: Args, res: dict) -> tuple[str, dict] | None:
    """The Markdown and the figures of a result (None, said on stdout, when no job has a result yet)."""
    if not res["jobs"]:
        print("no job results to report")
        return None
    md = [f"## Knowledge transfer between assembly sizes ({args.variant} network)\n", _describe(args, res) + "\n"]
    figs = {}
    net = res["planners"].get(label(args, "network"))
    base = net["jobs"].get("baseline") if net else None
    if net and net.get("many_to_one") and base is not None:
        md += _many_to_one_section(args, net, base)
        figs["many_to_one.png"] = _many_to_one_figure(args, net, base)
    if net and net.get("one_to_many"):
        md += _one_to_many_section(args, net["one_to_many"])
        figs["one_to_many.png"] = _one_to_many_figure(args, net["one_to_many"])
    for head in ("network_min_validity", "validity"):
        p = res["planners"].get(label(args, head))
        if p:
            md += _validity_section(args, head, p)
    md.append("\nTraining wall time [s]: " + ", ".join(f"{k} {v['train_seconds']:.0f}" for k, v in res["jobs"].items())
              + ("; validity model fit [s]: " + ", ".join(f"{k} {v['validity_fit_seconds']:.0f}"
                                                         for k, v in res["jobs"].items() if "validity_fit_seconds" in v)
                 if any("validity_fit_seconds" in v for v in res["jobs"].values()) else "") + "\n")
    return "\n".join(md), figs


def _many_to_one_section(args: Args, net: dict, base: dict) -> list[str]:
    """The network planner's many-to-one table against the baseline, and the mean drop."""
    rows = []
    for i, d in net["many_to_one"].items():
        b = base[i]
        rows.append([i, _auc(b["seq_auc"]), _auc(d["seq_auc"]), b["seq_auc"] - d["seq_auc"], b["step_auc"],
                     d["step_auc"], d["p1"], d["p2"]])
    md = [f"### {label(args, 'network')}: many-to-one (train on all sizes but i, test on i)\n",
          C.md_table(["i", "baseline seq AUC", "many-to-one seq AUC", "drop", "baseline step AUC",
                      "many-to-one step AUC", "P@1", "P@2"], rows),
          f"\nMean drop {100 * net['many_to_one_mean_drop']:.1f} AUC points "
          f"(thesis: {100 * C.THESIS_MANY_TO_ONE_DROP:.1f}).\n"]
    if any("†" in str(c) for r in rows for c in r):
        md.append(C.perfect_footnote("network") + "\n")
    return md


def _many_to_one_figure(args: Args, net: dict, base: dict):
    """Bars of the baseline's and the many-to-one models' complete-sequence AUC per size."""
    plt = C.plt()
    fig, ax = plt.subplots(figsize=(5, 3))
    ks = list(net["many_to_one"])
    ax.bar(np.arange(len(ks)) - 0.2, [base[i]["seq_auc"] for i in ks], 0.4, label="baseline")
    ax.bar(np.arange(len(ks)) + 0.2, [net["many_to_one"][i]["seq_auc"] for i in ks], 0.4, label="many-to-one")
    ax.set_xticks(range(len(ks)), [f"A{i}" for i in ks])
    ax.set_ylabel("complete-sequence AUC")
    ax.set_title(label(args, "network"), fontsize=9)
    ax.set_ylim(0, 1.05)
    ax.legend()
    fig.tight_layout()
    return fig


def _one_to_many_section(args: Args, otm: dict) -> list[str]:
    """The network planner's one-to-many tables (complete-sequence AUC, step AUC, P@1), the thesis's
    Table 5.1 values in parentheses."""
    sizes = sorted({j for d in otm.values() for j in d})

    def with_thesis(metric: str, thesis: dict) -> list:
        """One-to-many rows of ``metric``, the thesis's value in parentheses where it has one."""
        rows = []
        for i, d in otm.items():
            th = thesis.get(i, {})
            rows.append([f"A{i}"] + [f"{d[j][metric]:.2f}" + (f" ({th[j]:.2f})" if j in th else "")
                                     + (C.perfect_mark(d[j][metric]) if metric == "seq_auc" else "")
                                     if j in d else "-" for j in sizes])
        return rows

    head = ["trained on"] + [f"A{j}" for j in sizes]
    md = [f"### {label(args, 'network')}: one-to-many, complete-sequence AUC (thesis Table 5.1 in parentheses)\n"]
    seq_rows = with_thesis("seq_auc", C.THESIS_ONE_TO_MANY_SEQ_AUC)
    md.append(C.md_table(head, seq_rows))
    if any("†" in str(c) for r in seq_rows for c in r):
        md.append("\n" + C.perfect_footnote("network"))
    md += [f"\n### {label(args, 'network')}: one-to-many, step-by-step AUC (thesis in parentheses)\n",
           C.md_table(head, with_thesis("step_auc", C.THESIS_ONE_TO_MANY_STEP_AUC)),
           f"\n### {label(args, 'network')}: one-to-many, P@1\n",
           C.md_table(head, [[f"A{i}"] + [d[j]["p1"] if j in d else None for j in sizes] for i, d in otm.items()])]
    return md


def _one_to_many_figure(args: Args, otm: dict):
    """The one-to-many models' complete-sequence AUC against the test size."""
    plt = C.plt()
    sizes = sorted({j for d in otm.values() for j in d})
    fig, ax = plt.subplots(figsize=(5, 3))
    for i, d in otm.items():
        ax.plot(sizes, [d[j]["seq_auc"] if j in d else np.nan for j in sizes], "o-", label=f"trained on A{i}")
    ax.set_xlabel("test size")
    ax.set_ylabel("complete-sequence AUC")
    ax.set_title(label(args, "network"), fontsize=9)
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _validity_section(args: Args, head: str, p: dict) -> list[str]:
    """The table of a validity planner (``head``): seq AUC / top-1 replay of every job on every size."""
    sizes = sorted({j for d in p["jobs"].values() for j in d})
    rows = [[name] + [f"{d[j]['seq_auc']:.3f} / {d[j]['replay_success']:.3f}"
                      + C.perfect_mark(d[j]["seq_auc"], d[j]["replay_success"]) if j in d else "-" for j in sizes]
            for name, d in p["jobs"].items()]
    md = [f"\n### {label(args, head)}, threshold {p['threshold']}: seq AUC / top-1 replay\n",
          "Not in the thesis. The validity model is fitted on the same training records as the job's network.\n",
          C.md_table(["job (trained on)"] + [f"A{j}" for j in sizes], rows)]
    if "many_to_one_mean_drop" in p:
        md.append(f"\nMany-to-one mean drop: {100 * p['many_to_one_mean_drop']:.2f} AUC points.")
    if "†" in md[-1] or "†" in md[-2]:
        md.append("\n" + C.perfect_footnote("validity"))
    md.append("")
    return md


def main(argv=None) -> int:
    C.run_benchmark("benchmarks.knowledge_transfer", Args, argv, __doc__.split("\n")[0], run, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
