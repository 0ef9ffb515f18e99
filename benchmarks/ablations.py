"""Ablations: positional encodings (thesis Sec. 5.3.3, Fig. 5.6) and the improved network vs the original.

1. Positional encodings, on A_5 as in the thesis (train on a pool of 5-part assemblies, test on held-out
   5-part assemblies): sinusoidal (baseline), removed, random values, part/surface ids permuted at test
   time only, and permuted during training and test.
2. Network variant, on the mixed 3-7 dataset (one seeded split), decomposed (see ``VARIANT_PRESETS``):
   ``original`` (thesis), ``original+features`` (thesis network with the contact + workspace inputs),
   ``improved-arch`` (relational part layers, thesis inputs) and ``improved`` (both). Per-size AUCs,
   training time, parameters.

Outputs ``runs/ablations/`` (results.json, results.md, positional_encoding.png, variants.png).

Run (default budget, about 30 min on 2 cores)::

    .venv/bin/python benchmarks/ablations.py --dataset runs/data/default20k
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import _common as C  # benchmarks/ is sys.path[0] when a script here runs
import numpy as np

PE_SETTINGS = {
    "sinusoidal": ({}, {}),
    "removed": ({"pe_mode": "none"}, {}),
    "random": ({"pe_mode": "random"}, {}),
    "parts permuted (test)": ({}, {"permute_parts": True}),
    "surfaces permuted (test)": ({}, {"permute_surfaces": True}),
    "parts permuted (train+test)": ({"permute_parts": True}, {}),
    "surfaces permuted (train+test)": ({"permute_surfaces": True}, {}),
}
"""name -> (feature options at training, feature changes applied at test time only)."""

VARIANT_PRESETS = {
    "original": {"variant": "original"},
    "original+contact": {"variant": "original", "contact": True},
    "original+features": {"variant": "original", "contact": True, "workspace": True},
    "improved-arch": {"variant": "improved", "contact": False, "workspace": False},
    "improved-noworkspace": {"variant": "improved", "workspace": False},
    "improved": {"variant": "improved"},
    "improved+stateblock": {"variant": "improved", "state_blocks": 1},
}
"""Named model options of the variant study (``--variants`` takes a comma list of these names)."""


@dataclass
class Args:
    dataset: str = field(default="runs/data/default20k", metadata={"help": "dataset directory"})
    out: str = field(default="runs/ablations", metadata={"help": "output directory"})
    epochs: int = field(default=10, metadata={"help": "max training epochs per model"})
    pe_size: int = field(default=5, metadata={"help": "assembly size of the PE ablation (thesis: 5)"})
    pe_max_assemblies: int | None = field(default=1500, metadata={"help": "records of that size used"})
    pe_variant: str = field(default="improved", metadata={"help": "network of the PE ablation"})
    variants: str = field(default="original,original+features,improved-arch,improved",
                          metadata={"help": "comma list of VARIANT_PRESETS names"})
    variant_max_assemblies: int | None = field(default=4000, metadata={"help": "records for the variant study"})
    test_fraction: float = 0.2
    max_test: int | None = field(default=400, metadata={"help": "cap on test assemblies"})
    skip_pe: bool = False
    skip_variants: bool = False
    patience: int | None = 3
    threshold: float = 0.5
    seed: int = 0
    threads: int | None = None
    progress: bool = False
    variant: str = "improved"  # used by _common.train; overridden per model
    lr_schedule: str = field(default="constant", metadata={"help": "constant (thesis) | cosine"})
    only: str = field(default="", metadata={"help": "comma list of jobs to compute here (pe_..., variant_<name>)"})
    report_only: bool = field(default=False, metadata={"help": "only aggregate stored job results"})


def _with_features(pol, **changes):
    from agents.model import GraphAssemblyNetwork
    from agents.planner import BCPolicy

    model = GraphAssemblyNetwork(pol.config.with_features(**changes))
    model.load_state_dict(pol.model.state_dict())
    return BCPolicy(model, threshold=pol.threshold)


def _variant_kwargs(spec: str) -> dict:
    if spec not in VARIANT_PRESETS:
        raise SystemExit(f"unknown variant {spec!r}; choose from {sorted(VARIANT_PRESETS)}")
    return dict(VARIANT_PRESETS[spec])


def run(args: Args) -> dict:
    from agents.evaluation import evaluate_records

    C.setup(args.seed, args.threads)
    res: dict = {"dataset": args.dataset}
    if not args.skip_pe:
        data = C.load_feasible(args.dataset, None, args.seed, sizes=[args.pe_size])
        if args.pe_max_assemblies and args.pe_max_assemblies < len(data):
            data = data[: args.pe_max_assemblies]
        pool, test = data.split((1 - args.test_fraction, args.test_fraction), seed=args.seed)
        test = test[: args.max_test] if args.max_test else test
        res["pe"] = {"size": args.pe_size, "train": len(pool), "test": len(test), "results": {}}
        base_key = {k: getattr(args, k) for k in ("dataset", "epochs", "pe_size", "pe_max_assemblies", "pe_variant",
                                                  "test_fraction", "max_test", "patience", "threshold", "seed",
                                                  "lr_schedule")}
        by_train: dict[tuple, list[str]] = {}
        for name, (train_opts, _) in PE_SETTINGS.items():
            by_train.setdefault(tuple(sorted(train_opts.items())), []).append(name)
        for tkey, names in by_train.items():
            train_opts = dict(tkey)
            job = "pe_" + ("_".join(f"{k}-{v}" for k, v in tkey) or "sinusoidal")

            def fn(train_opts=train_opts, names=names):
                pol = C.train(pool, args, variant=args.pe_variant, **train_opts)
                out = {}
                for name in names:
                    test_opts = PE_SETTINGS[name][1]
                    ev = _with_features(pol, **test_opts) if test_opts else pol
                    rep = evaluate_records(ev, test, threshold=args.threshold, replay="table")
                    d = rep.by_size[args.pe_size]
                    out[name] = {"seq_auc": d["seq_auc"], "step_auc": d["step_auc"], "p1": d["p_at_k"].get(1),
                                 "replay_success": d["replay_success"],
                                 "train_seconds": pol.train_info["wall_seconds"]}
                return out

            got = C.cached_job(args, job, {**base_key, "train_opts": train_opts}, fn)
            for name, d in (got or {}).items():
                res["pe"]["results"][name] = d
                print(f"PE {name}: seq AUC {d['seq_auc']:.3f} step AUC {d['step_auc']:.3f}", flush=True)
        res["pe"]["results"] = {k: res["pe"]["results"][k] for k in PE_SETTINGS if k in res["pe"]["results"]}
    if not args.skip_variants:
        data = C.load_feasible(args.dataset, args.variant_max_assemblies or None, args.seed)
        train, test = data.split((1 - args.test_fraction, args.test_fraction), seed=args.seed + 1)
        if args.max_test and len(test) > args.max_test:
            frac = args.max_test / len(test)
            test, _ = test.split((frac, 1 - frac), seed=args.seed)
        res["variants"] = {"train": len(train), "test": len(test), "results": {}}
        vkey = {k: getattr(args, k) for k in ("dataset", "epochs", "variant_max_assemblies", "test_fraction",
                                              "max_test", "patience", "threshold", "seed", "lr_schedule")}
        for spec in [s.strip() for s in args.variants.split(",") if s.strip()]:
            def fn(spec=spec):
                pol = C.train(train, args, **_variant_kwargs(spec))
                rep = evaluate_records(pol, test, threshold=args.threshold, replay="table")
                info = pol.train_info
                return {
                    "parameters": pol.model.num_parameters(),
                    "train_seconds": info["wall_seconds"],
                    "epochs_run": len(info["history"]),
                    "best_val_loss": info["best_val_loss"],
                    "seq_auc_macro": rep.seq_auc_macro,
                    "step_auc_macro": rep.step_auc_macro,
                    "replay_success": rep.replay_success,
                    "by_size": {n: {k: d[k] for k in ("seq_auc", "step_auc", "replay_success", "plan_ms_median")}
                                | {"p1": d["p_at_k"].get(1)} for n, d in rep.by_size.items()},
                }

            r = C.cached_job(args, f"variant_{spec}", {**vkey, "spec": spec}, fn)
            if r is None:
                continue
            res["variants"]["results"][spec] = r
            print(f"variant {spec}: seq AUC macro {r['seq_auc_macro']:.3f}, step {r['step_auc_macro']:.3f}, "
                  f"replay {r['replay_success']:.3f}, train {r['train_seconds']:.0f} s", flush=True)
    return res


def report(args: Args, res: dict) -> tuple[str, dict]:
    md, figs = [], {}
    plt = C.plt()
    if "pe" in res:
        pe = res["pe"]
        md.append(f"## Positional-encoding ablation on A{pe['size']} ({args.pe_variant} network; "
                  f"{pe['train']} training / {pe['test']} test assemblies)\n")
        rows = [[k, v["seq_auc"], v["step_auc"], v["p1"], v["replay_success"]] for k, v in pe["results"].items()]
        md.append(C.md_table(["encoding", "seq AUC", "step AUC", "P@1", "top-1 replay"], rows))
        fig, ax = plt.subplots(figsize=(7, 3))
        names = list(pe["results"])
        ax.bar(range(len(names)), [pe["results"][k]["seq_auc"] for k in names])
        ax.set_xticks(range(len(names)), names, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel("complete-sequence AUC")
        ax.set_ylim(0, 1.05)
        fig.tight_layout()
        figs["positional_encoding.png"] = fig
    if "variants" in res:
        v = res["variants"]
        md.append(f"\n## Network variants ({v['train']} training / {v['test']} test assemblies, sizes 3-7)\n")
        specs = list(v["results"])
        sizes = sorted({int(n) for s in specs for n in v["results"][s]["by_size"]})
        rows = []
        for s in specs:
            r = v["results"][s]
            rows.append([s, r["parameters"], r["train_seconds"], r["epochs_run"], r["seq_auc_macro"],
                         r["step_auc_macro"], r["replay_success"]]
                        + [r["by_size"].get(n, r["by_size"].get(str(n), {})).get("seq_auc") for n in sizes])
        md.append(C.md_table(["variant", "params", "train s", "epochs", "seq AUC (macro)", "step AUC (macro)",
                              "top-1 replay"] + [f"seq AUC A{n}" for n in sizes], rows))
        fig, ax = plt.subplots(figsize=(5, 3))
        for s in specs:
            bs = v["results"][s]["by_size"]
            ax.plot(sizes, [bs.get(n, bs.get(str(n), {})).get("seq_auc", np.nan) for n in sizes], "o-", label=s)
        ax.set_xlabel("assembly size")
        ax.set_ylabel("complete-sequence AUC")
        ax.set_ylim(0, 1.05)
        ax.legend()
        fig.tight_layout()
        figs["variants.png"] = fig
    return "\n".join(md), figs


def main(argv=None) -> int:
    args = C.parse_args(Args, argv, __doc__.split("\n")[0])
    res = run(args)
    md, figs = report(args, res)
    C.write_outputs(args.out, args, res, md, figs, C.command_line("benchmarks/ablations.py", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())

