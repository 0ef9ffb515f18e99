"""What the binary set-size baseline needs (thesis Sec. 4.5.2, Table 5.2): ``set_size[binary, relational]``
trained on infeasible assemblies too, under the training choices that could explain why it stays below the
thesis's 0.96 / 0.98 ROC AUC in ``benchmarks/feasibility.py``.

Variants, each a relational network behaviour-cloned with the thesis's binary setting (an infeasible
assembly enters as its initial state with an all-zero target) and scored by the best sequence score of its
planner (:func:`agents.fit_feasibility` with ``method="set_size", set_size={"binary": True}``):

* ``natural``: the first ``--max-train`` records of that size of ``--train-dataset`` (the natural mix,
  about 10% infeasible as in the thesis's dataset), ``--epochs`` epochs -- the setting of
  ``benchmarks/feasibility.py``;
* ``natural, thesis epochs``: the same for ``--thesis-epochs`` (33, thesis Sec. 5.3);
* ``natural, infeasible x K``: every infeasible record repeated ``--repeat`` times (about as many infeasible
  as feasible assemblies);
* ``balanced data``: ``--max-train`` records of ``--balanced-dataset`` (half of them infeasible).

Every variant is tested on the in-size balanced test set of ``benchmarks/feasibility.py`` (the same
``--test-datasets``, ``--per-class`` and ``--val-per-class``), overall and per kind of infeasibility
(:func:`experts.explain_infeasible` on the stored tables).

Data: as ``benchmarks/feasibility.py``, plus the balanced training sets::

    for n in 5 6; do asp-gym generate runs/data/feas_train$n --num 2500 --min-parts $n --max-parts $n \\
        --infeasible-fraction 0.5 --seed 2$n --workers 2; done
    .venv/bin/python -m benchmarks.feasibility_binary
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
    raise SystemExit("benchmarks/feasibility_binary.py: run it from the repository root as "
                     "`python -m benchmarks.feasibility_binary`") from None


@dataclass
class Args:
    train_dataset: str = field(default="runs/data/default20k", metadata={"help": "natural-mix expert dataset"})
    balanced_dataset: str = field(default="runs/data/feas_train{n}", metadata={
        "help": "balanced training dataset per size ({n}: the size)"})
    test_datasets: tuple[str, ...] = field(default=("runs/data/feas_test5", "runs/data/feas_test6"),
                                           metadata={"help": "balanced test datasets"})
    out: str = field(default="runs/feasibility_binary", metadata={"help": "per-job results"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = ""
    sizes: tuple[int, ...] = field(default=(5, 6), metadata={"help": "training = test sizes"})
    max_train: int = field(default=2500, metadata={"help": "training records per variant"})
    per_class: int = field(default=500, metadata={"help": "test assemblies per class"})
    val_per_class: int = field(default=100, metadata={"help": "assemblies per class skipped (the feasibility "
                                                              "benchmark's validation ones)"})
    epochs: int = field(default=12, metadata={"help": "epochs of the natural variants"})
    thesis_epochs: int = field(default=33, metadata={"help": "epochs of the thesis-epochs variant"})
    repeat: int = field(default=7, metadata={"help": "repeats of each infeasible record (infeasible x K)"})
    seed: int = 0
    threads: int | None = field(default=1, metadata={"help": "torch threads (1 = one core)"})
    only: str = field(default="", metadata={"help": "comma list of job names this process computes"})

    def __post_init__(self) -> None:
        if self.max_train < 2 or self.per_class < 1 or self.epochs < 1 or self.thesis_epochs < 1 or self.repeat < 1:
            raise SystemExit("--max-train must be >= 2 and --per-class, --epochs, --thesis-epochs, --repeat >= 1")


VARIANTS = ("natural", "natural, thesis epochs", "natural, infeasible x K", "balanced data")


def _job(variant: str, size: int, train: list, tests: list, args: Args) -> dict:
    from agents import TrainConfig, fit_feasibility, network_config, train_bc
    from agents.feasibility import hold_out
    from agents.metrics import roc_auc, roc_auc_per_kind
    from experts import infeasibility_kinds

    t0 = time.perf_counter()
    epochs = args.thesis_epochs if variant == "natural, thesis epochs" else args.epochs
    train, held = hold_out(train, seed=args.seed)  # the threshold's records, kept from the network
    recs = list(train)
    if variant == "natural, infeasible x K":
        recs += [r for r in train if not r.feasible] * (args.repeat - 1)
    tc = TrainConfig.thesis(epochs=epochs, seed=args.seed, binary=True, num_threads=args.threads, progress=False)
    pol = train_bc(recs, network=network_config("relational"), train=tc, validity=False)
    train_seconds = time.perf_counter() - t0
    scorer = fit_feasibility(train, method="set_size", set_size={"binary": True}, policy=pol, val_records=held,
                             seed=args.seed, num_threads=args.threads)
    s = scorer.scores([r.assembly for r in tests])
    y = np.array([int(r.feasible) for r in tests])
    kinds = infeasibility_kinds(tests)
    by_kind = roc_auc_per_kind(s, y, kinds)
    return {"variant": variant, "size": size, "epochs": epochs, "train_assemblies": len(train),
            "train_infeasible": sum(not r.feasible for r in train), "train_samples_records": len(recs),
            "roc_auc": roc_auc(y, s), "roc_auc_by_kind": by_kind,
            "test_infeasible_by_kind": {k: int((kinds == k).sum()) for k in by_kind},
            "train_seconds": train_seconds, "seconds": time.perf_counter() - t0}


def main(argv=None) -> int:
    import experts

    args = C.parse_args(Args, argv, __doc__.splitlines()[0])
    C.setup(args.threads)
    name = C.result_name("feasibility_binary", args.name)
    command = C.command_line("benchmarks.feasibility_binary", argv)
    natural = experts.load_dataset(args.train_dataset)
    test_all = [r for path in args.test_datasets for r in experts.load_dataset(path)]
    results: dict = {"variants": list(VARIANTS), "by_size": {}}
    for n in args.sizes:
        tests = C.balanced(test_all, n, args.per_class, skip=args.val_per_class)
        if len(tests) < 2 * args.per_class:
            raise SystemExit(f"--test-datasets: fewer than {args.per_class} assemblies per class of size {n} after "
                             f"the {args.val_per_class} skipped ones")
        nat = [r for r in natural if r.num_parts == n][: args.max_train]
        bal = [r for r in experts.load_dataset(args.balanced_dataset.format(n=n)) if r.num_parts == n][: args.max_train]
        per = {}
        for v in VARIANTS:
            train = bal if v == "balanced data" else nat
            key = {"variant": v, "size": n, "max_train": args.max_train, "per_class": args.per_class,
                   "val_per_class": args.val_per_class, "epochs": args.epochs, "thesis_epochs": args.thesis_epochs,
                   "repeat": args.repeat, "seed": args.seed, "train": args.train_dataset,
                   "balanced": args.balanced_dataset.format(n=n)}
            slug = v.replace(", ", "_").replace(" ", "_")
            per[v] = C.cached_job(args, f"A{n}_{slug}", key, lambda v=v, train=train, n=n, tests=tests: _job(v, n, train, tests, args))
            if per[v] is not None:
                print(f"A{n} {v:26s} ROC AUC {per[v]['roc_auc']:.3f}", flush=True)
        results["by_size"][str(n)] = per
    C.write_outputs(name, args, results, markdown(results, args), None, command)
    return 0


def markdown(results: dict, args: Args) -> str:
    """The Markdown of a result (rebuilt from the result file alone)."""
    kinds = sorted({k for per in results["by_size"].values() for r in per.values() if r
                    for k in r["roc_auc_by_kind"]})
    rows = []
    for n, per in results["by_size"].items():
        for v, r in per.items():
            if r is None:
                rows.append([n, v.replace("K", str(args.repeat)), *["not run"] * (3 + len(kinds))])
                continue
            rows.append([n, v.replace("K", str(args.repeat)), f"{r['train_infeasible']} of {r['train_assemblies']}",
                         r["epochs"], C.fmt(r["roc_auc"]), *[C.fmt(r["roc_auc_by_kind"].get(k)) for k in kinds]])
    return "\n".join([
        "## The binary set-size baseline under other training choices", "",
        f"`set_size[binary, relational]` (thesis Table 5.2: 0.96 on A5, 0.98 on A6 with the thesis's network on its "
        f"simulator); in-size balanced test sets of {args.per_class} feasible + {args.per_class} infeasible "
        "assemblies (those of `benchmarks/feasibility.py`); the last columns: feasible against only the infeasible "
        "assemblies of one kind (`experts.explain_infeasible`).", "",
        C.md_table(["parts", "training data", "infeasible in training", "epochs", "ROC AUC",
                    *[f"ROC AUC, {k.replace('_', ' ')}" for k in kinds]], rows), ""])


if __name__ == "__main__":
    raise SystemExit(main())
