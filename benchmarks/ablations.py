"""Ablations: positional encodings (thesis Sec. 5.3.3, Fig. 5.6) and what the thesis network lacks here.

1. Positional encodings, on A_5 as in the thesis (train on a pool of 5-part assemblies, test on held-out
   5-part assemblies): sinusoidal (baseline), removed, random values, part/surface ids permuted at test
   time only, and permuted during training and test (``PE_SETTINGS``).
2. The thesis network on the mixed 3-7 dataset (one seeded split): which smallest change makes it learn
   this environment's expert. ``PRESETS`` (``--variants`` takes a comma list of their ids, ``PRESET_IDS``)
   change one thing at a time: the assembled-flags reach the surface blocks (``state_blocks``), a layer
   norm replaces the per-graph instance norm before the head (``norm="layer"``), the inputs say where
   parts are relative to the robot (``FeatureConfig(workspace=True)``) or how surfaces touch
   (``contact``), up to the relational network (``agents.network_config("relational")``). Per preset:
   parameters, complete-sequence AUC (macro and per size), step AUC, top-1 replay, training time.

Writes ``benchmarks/results/ablations[_<name>].json``, ``.md``, ``_positional_encoding.png`` and
``_thesis_network.png`` (``--results-dir`` elsewhere, ``--name`` suffixes the name). Each trained model
is a job whose result is stored in ``<out>/jobs/<job>.json`` and reused by a later run with the same
settings (``--only pe_sinusoidal,preset_thesis`` splits the jobs between processes, ``--report-only``
aggregates; ``--backend ray`` runs each study's jobs concurrently as Ray tasks, ``benchmarks/_jobs.py``).

Run (the default budget: the presets on 4000 assemblies, at most 10 epochs each)::

    .venv/bin/python -m benchmarks.ablations --dataset runs/data/default20k --threads 1
"""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass, field, replace

import numpy as np

from agents import NetworkConfig, network_config
from agents.features import FeatureConfig

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/ablations.py: run it from the repository root as "
                     "`python -m benchmarks.ablations`") from None
from benchmarks import _jobs as J

NAME = "ablations"
CACHE_VERSION = 2
"""Bumped when a job result's content changes, so older job caches are recomputed."""

PE_SETTINGS = {
    "sinusoidal": ({}, {}),
    "removed": ({"pe_mode": "none"}, {}),
    "random": ({"pe_mode": "random"}, {}),
    "parts permuted (test)": ({}, {"permute_parts": True}),
    "surfaces permuted (test)": ({}, {"permute_surfaces": True}),
    "parts permuted (train+test)": ({"permute_parts": True}, {}),
    "surfaces permuted (train+test)": ({"permute_surfaces": True}, {}),
}
"""name -> (FeatureConfig changes at training, FeatureConfig changes applied at test time only)."""

_THESIS = network_config("thesis")
PRESETS: dict[str, NetworkConfig] = {
    "thesis": _THESIS,
    "thesis + flags to surfaces": replace(_THESIS, state_blocks=1),
    "thesis + flags to all surface blocks": replace(_THESIS, state_blocks=3),
    "thesis + layer norm": replace(_THESIS, norm="layer"),
    "thesis + workspace": replace(_THESIS, features=FeatureConfig(workspace=True)),
    "thesis + contact + workspace": replace(_THESIS, features=FeatureConfig(contact=True, workspace=True)),
    "thesis + flags to surfaces + layer norm": replace(_THESIS, state_blocks=1, norm="layer"),
    "thesis + flags to surfaces + layer norm + workspace": replace(_THESIS, state_blocks=1, norm="layer",
                                                                    features=FeatureConfig(workspace=True)),
    "relational, thesis inputs": network_config("relational", features=FeatureConfig()),
    "relational": network_config("relational"),
}
"""The thesis-network study: preset name -> network (the thesis's, one change at a time, up to the relational
network)."""
PRESET_IDS = dict(zip(
    ("thesis", "thesis_sb1", "thesis_sb3", "thesis_ln", "thesis_ws", "thesis_cws", "thesis_sb1_ln", "thesis_sb1_ln_ws",
     "relational_thesis_inputs", "relational"), PRESETS, strict=True))
"""Short id (``--variants``, result JSON, job names) -> preset name (Markdown)."""
PRESET_CHANGES = {
    "thesis": "none (thesis Table 4.1)",
    "thesis_sb1": "state_blocks=1: the assembled-flag of a surface's part enters the last surface block",
    "thesis_sb3": "state_blocks=3: the flag enters every surface block",
    "thesis_ln": "norm='layer': per-node layer norm, no per-graph instance norm before the head",
    "thesis_ws": "FeatureConfig(workspace=True): part and surface positions relative to the robot",
    "thesis_cws": "FeatureConfig(contact=True, workspace=True): + four surface-contact edge attributes",
    "thesis_sb1_ln": "state_blocks=1, norm='layer'",
    "thesis_sb1_ln_ws": "state_blocks=1, norm='layer', workspace=True",
    "relational_thesis_inputs": "relation_layers=3: relational attention over the part graph, thesis inputs",
    "relational": "network_config('relational'): relation_layers=3, contact=True, workspace=True",
}
"""Short id -> what the preset changes (Markdown)."""


@dataclass
class Args(J.JobArgs):  # --backend ray runs the jobs of each study concurrently as Ray tasks
    dataset: str = field(default="runs/data/default20k", metadata={"help": "dataset directory"})
    out: str = field(default="runs/ablations", metadata={"help": "directory of the per-job results"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = field(default="", metadata={"help": "suffix of the result files' name (ablations_<name>), to commit "
                                                    "several configurations side by side"})
    epochs: int = field(default=10, metadata={"help": "max training epochs per model"})
    pe_size: int = field(default=5, metadata={"help": "assembly size of the PE ablation (thesis: 5)"})
    pe_max_assemblies: int | None = field(default=1500, metadata={"help": "records of that size used"})
    pe_variant: str = field(default="relational", metadata={"help": "network of the PE ablation",
                                                            "choices": ("thesis", "relational")})
    variants: str = field(default=",".join(PRESET_IDS), metadata={"help": "comma list of the thesis-network study's "
                                                                           "preset ids: " + ", ".join(PRESET_IDS)})
    variant_max_assemblies: int | None = field(default=4000, metadata={"help": "feasible records of the "
                                                                               "thesis-network study (0: all)"})
    test_fraction: float = field(default=0.2, metadata={"help": "held-out share"})
    max_test: int | None = field(default=400, metadata={"help": "cap on test assemblies"})
    skip_pe: bool = field(default=False, metadata={"help": "skip the positional-encoding ablation"})
    skip_variants: bool = field(default=False, metadata={"help": "skip the thesis-network study"})
    patience: int | None = field(default=3, metadata={"help": "early-stopping patience (none: never stop early)"})
    threshold: float = field(default=0.5, metadata={"help": "planner threshold (head network; thesis: 0.5)"})
    replay: str = field(default="table", metadata={"help": "how the top sequence is replayed",
                                                   "choices": ("env", "table")})
    seed: int = field(default=0, metadata={"help": "seed of the subsets, the splits, the training and the "
                                                   "test-time random features"})
    threads: int | None = field(default=None, metadata={"help": "torch threads"})
    progress: bool = field(default=False, metadata={"help": "progress bars"})
    only: str = field(default="", metadata={"help": "comma list of jobs to compute here (pe_..., preset_<id>)"})
    report_only: bool = field(default=False, metadata={"help": "only aggregate stored job results"})


def preset_ids(spec: str) -> list[str]:
    """The preset ids of a ``--variants`` comma list (ids or preset names)."""
    by_name = {v: k for k, v in PRESET_IDS.items()}
    out = []
    for s in (x.strip() for x in spec.split(",")):
        if not s:
            continue
        pid = s if s in PRESET_IDS else by_name.get(s)
        if pid is None:
            raise SystemExit(f"unknown preset {s!r}; choose from {', '.join(PRESET_IDS)}")
        out.append(pid)
    return out


def _with_features(pol, **changes):
    """The same trained weights with other feature construction (test-time-only ablations)."""
    from agents import BCPolicy
    from agents.model import GraphAssemblyNetwork

    model = GraphAssemblyNetwork(replace(pol.config, features=replace(pol.config.features, **changes)))
    model.load_state_dict(pol.model.state_dict())
    return BCPolicy(model, search=pol.search, robot=pol.robot)


def _evaluate(args: Args, pol, test):
    """``evaluate_records`` with head network; random test-time features (random encodings, permutations)
    drawn reproducibly: torch's RNG is seeded with ``args.seed`` inside a fork, the global state is left
    as it was (the step metric draws from it; each plan seeds its own generator)."""
    import torch

    from agents import evaluate_records

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(args.seed)
        return evaluate_records(pol.with_search(head="network", threshold=args.threshold), test, replay=args.replay)


def run(args: Args) -> dict:
    """Both studies (each skipped with ``--skip-pe`` / ``--skip-variants``); the jobs computed or reused."""
    C.setup(args.threads)
    res: dict = {"dataset": args.dataset}
    if not args.skip_pe:
        res["pe"] = _pe_study(args)
    if not args.skip_variants:
        res["variants"] = _variant_study(args)
    return res


def _pe_study(args: Args) -> dict:
    """The positional-encoding ablation: one network per training setting (a job), evaluated under each test-time
    setting of :data:`PE_SETTINGS` that shares that training."""
    data = C.load_feasible(args.dataset, None, args.seed, sizes=[args.pe_size])
    if args.pe_max_assemblies and args.pe_max_assemblies < len(data):
        data = data[: args.pe_max_assemblies]
    pool, test = data.split((1 - args.test_fraction, args.test_fraction), seed=args.seed)
    test = test[: args.max_test] if args.max_test else test
    pe = {"size": args.pe_size, "variant": args.pe_variant, "train": len(pool), "test": len(test), "results": {}}
    base_key = {"cache_version": CACHE_VERSION,
                **{k: getattr(args, k) for k in ("dataset", "epochs", "pe_size", "pe_max_assemblies", "pe_variant",
                                                 "test_fraction", "max_test", "patience", "threshold", "seed",
                                                 "replay")}}
    by_train: dict[tuple, list[str]] = {}
    for name, (train_opts, _) in PE_SETTINGS.items():
        by_train.setdefault(tuple(sorted(train_opts.items())), []).append(name)
    pe_jobs = [J.Job("pe_" + ("_".join(f"{k}-{v}" for k, v in tkey) or "sinusoidal"),
                     {**base_key, "train_opts": dict(tkey)},
                     functools.partial(_pe_job, args, pool, test, dict(tkey), names))
               for tkey, names in by_train.items()]
    for got in J.cached_jobs(args, pe_jobs).values():
        for name, d in (got or {}).items():
            pe["results"][name] = d
            print(f"PE {name}: seq AUC {d['seq_auc']:.3f} step AUC {d['step_auc']:.3f}", flush=True)
    pe["results"] = {k: pe["results"][k] for k in PE_SETTINGS if k in pe["results"]}
    return pe


def _pe_job(args: Args, pool, test, train_opts: dict, names: list[str]) -> dict:
    """One PE job: a network trained with ``train_opts``, evaluated under the test-time settings ``names``."""
    nc = network_config(args.pe_variant)
    pol = C.train(pool, args, network=replace(nc, features=replace(nc.features, **train_opts)))
    out = {}
    for name in names:
        test_opts = PE_SETTINGS[name][1]
        rep = _evaluate(args, _with_features(pol, **test_opts) if test_opts else pol, test)
        d = rep.by_size[args.pe_size]
        out[name] = {"seq_auc": d["seq_auc"], "step_auc": d["step_auc"], "p1": d["p_at_k"].get(1),
                     "replay_success": d["replay_success"], "epochs_run": len(pol.train_info["history"]),
                     "train_seconds": pol.train_info["wall_seconds"]}
    return out


def _variant_study(args: Args) -> dict:
    """The thesis-network study: one job per preset of ``--variants``, all on one seeded split."""
    ids = preset_ids(args.variants)
    data = C.load_feasible(args.dataset, args.variant_max_assemblies or None, args.seed)
    train, test = data.split((1 - args.test_fraction, args.test_fraction), seed=args.seed + 1)
    if args.max_test and len(test) > args.max_test:
        frac = args.max_test / len(test)
        test, _ = test.split((frac, 1 - frac), seed=args.seed)
    variants = {"num_feasible_used": len(data), "train": len(train), "test": len(test),
                "test_by_size": {n: len(d) for n, d in test.by_size().items()}, "results": {}}
    vkey = {"cache_version": CACHE_VERSION,
            **{k: getattr(args, k) for k in ("dataset", "epochs", "variant_max_assemblies", "test_fraction",
                                             "max_test", "patience", "threshold", "seed", "replay")}}
    variant_jobs = [J.Job(f"preset_{pid}", {**vkey, "network": PRESETS[PRESET_IDS[pid]].to_dict()},
                          functools.partial(_preset_job, args, train, test, PRESETS[PRESET_IDS[pid]])) for pid in ids]
    got = J.cached_jobs(args, variant_jobs)
    for pid in ids:
        nc = PRESETS[PRESET_IDS[pid]]
        r = got[f"preset_{pid}"]
        if r is None:
            continue
        variants["results"][pid] = {"label": PRESET_IDS[pid], "network": nc.to_dict(), **r}
        print(f"preset {pid} ({PRESET_IDS[pid]}): seq AUC macro {r['seq_auc_macro']:.3f}, step "
              f"{r['step_auc_macro']:.3f}, replay {r['replay_success']:.3f}, train {r['train_seconds']:.0f} s",
              flush=True)
    return variants


def _preset_job(args: Args, train, test, nc: NetworkConfig) -> dict:
    """One preset's job: the network ``nc`` trained and evaluated."""
    pol = C.train(train, args, network=nc)
    rep = _evaluate(args, pol, test)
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


def _size(d: dict, n: int) -> dict:
    return d.get(n, d.get(str(n), {}))


def _n(k, word: str) -> str:
    return f"{k} {word}" + ("" if k == 1 else "s")


def _auc(x) -> str:
    return C.fmt(x) + C.perfect_mark(x)


def report(args: Args, res: dict) -> tuple[str, dict]:
    """The Markdown and the figures (by file suffix) of a result."""
    replay = "AssemblySeq-v0 (MuJoCo)" if args.replay == "env" else "the record's validity table (the env's pure core)"
    parts = []
    if "pe" in res:
        parts.append(f"the positional-encoding ablation on A{res['pe']['size']} ({res['pe']['variant']} network, "
                     f"{len(res['pe']['results'])} settings)")
    if "variants" in res:
        parts.append(f"the thesis-network study ({len(res['variants']['results'])} presets, from the thesis "
                     "network one change at a time up to the relational network)")
    md = ["## Ablations\n",
          f"Dataset `{args.dataset}`; every model is trained once for at most {_n(args.epochs, 'epoch')} "
          f"(early-stopping patience {args.patience}, seed {args.seed}) and plans with head network at threshold "
          f"{args.threshold}. Run: {' and '.join(parts) or 'nothing'}.\n"]
    figs = {}
    if "pe" in res:
        md += _pe_section(args, res["pe"], replay)
        if res["pe"]["results"]:
            figs["positional_encoding.png"] = _pe_figure(res["pe"])
    if "variants" in res:
        md += _variants_section(args, res["variants"], replay)
        if res["variants"]["results"]:
            figs["thesis_network.png"] = _variants_figure(res["variants"]["results"])
    return "\n".join(md), figs


def _pe_section(args: Args, pe: dict, replay: str) -> list[str]:
    """The Markdown of the positional-encoding ablation."""
    md = [f"### Positional-encoding ablation on A{pe['size']} (thesis Sec. 5.3.3)\n",
          f"The first {args.pe_max_assemblies} feasible {pe['size']}-part assemblies of `{args.dataset}`, "
          f"split (seed {args.seed}) into {pe['train']} training / {pe['test']} test assemblies. One "
          f"{pe['variant']} network per training setting, at most {_n(args.epochs, 'epoch')} (early-stopping "
          f"patience {args.patience}); the test-only settings change the trained network's inputs at test "
          f"time. Planner: Algorithm 1 with head network at threshold {args.threshold}, every sequence; the "
          f"top-ranked sequence is replayed through {replay}.\n"]
    rows = [[k, _auc(v["seq_auc"]), v["step_auc"], v["p1"], _auc(v["replay_success"]), v["epochs_run"],
             f"{v['train_seconds']:.0f}"] for k, v in pe["results"].items()]
    md.append(C.md_table(["encoding", "seq AUC", "step AUC", "P@1", "top-1 replay", "epochs run", "train s"], rows))
    if any("†" in str(c) for r in rows for c in r):
        md.append("\n" + C.perfect_footnote("network"))
    return md


def _pe_figure(pe: dict):
    """Bars of the complete-sequence AUC per positional-encoding setting."""
    plt = C.plt()
    fig, ax = plt.subplots(figsize=(7, 3))
    names = list(pe["results"])
    ax.bar(range(len(names)), [pe["results"][k]["seq_auc"] for k in names])
    ax.set_xticks(range(len(names)), names, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("complete-sequence AUC")
    ax.set_title(f"{pe['variant']} network, A{pe['size']}", fontsize=9)
    ax.set_ylim(0, 1.05)
    fig.tight_layout()
    return fig


def _variants_section(args: Args, v: dict, replay: str) -> list[str]:
    """The Markdown of the thesis-network study: what each preset changes, then its results."""
    pres = v["results"]
    md = ["\n### The thesis network: which smallest change makes it learn this environment's expert\n",
          f"One seeded split (seed {args.seed + 1}) of the {v['num_feasible_used']} feasible assemblies "
          f"used of `{args.dataset}`"
          + (f" (a seeded subset of at most {args.variant_max_assemblies})" if args.variant_max_assemblies else "")
          + f": {v['train']} training / {v['test']} test assemblies "
          f"({', '.join(f'A{n}: {c}' for n, c in v['test_by_size'].items())} in the test set). Each preset "
          f"is trained once (seed {args.seed}) for at most {_n(args.epochs, 'epoch')} (early-stopping patience "
          f"{args.patience}) and plans with head network at threshold {args.threshold} (Algorithm 1, every "
          f"sequence); the top-ranked sequence is replayed through {replay}.\n",
          C.md_table(["preset", "change to the thesis network"],
                     [[p["label"], PRESET_CHANGES.get(pid, "")] for pid, p in pres.items()]),
          ""]
    sizes = sorted({int(n) for p in pres.values() for n in p["by_size"]})
    rows = [[p["label"], f"{p['parameters']:,}", _auc(p["seq_auc_macro"]),
             *(_auc(_size(p["by_size"], n).get("seq_auc")) for n in sizes), p["step_auc_macro"],
             _auc(p["replay_success"]), p["epochs_run"], f"{p['train_seconds']:.0f}"] for p in pres.values()]
    md.append(C.md_table(["preset", "params", "seq AUC (macro)"] + [f"seq AUC A{n}" for n in sizes]
                         + ["step AUC (macro)", "top-1 replay", "epochs run", "train s"], rows))
    if any("†" in str(c) for r in rows for c in r):
        md.append("\n" + C.perfect_footnote("network"))
    if pres:
        best = max(pres.values(), key=lambda p: -1.0 if np.isnan(p["seq_auc_macro"]) else p["seq_auc_macro"])
        md.append(f"\nHighest complete-sequence AUC (macro): {best['label']}, {best['seq_auc_macro']:.3f}"
                  + (f"; the thesis network: {pres['thesis']['seq_auc_macro']:.3f}" if "thesis" in pres else "")
                  + ".\n")
    return md


def _variants_figure(pres: dict):
    """Horizontal bars of each preset's complete-sequence AUC and top-1 replay."""
    plt = C.plt()
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(pres) + 1.2))
    names = [p["label"] for p in pres.values()]
    y = np.arange(len(names))
    ax.barh(y - 0.2, [p["seq_auc_macro"] for p in pres.values()], 0.4, label="seq AUC (macro)")
    ax.barh(y + 0.2, [p["replay_success"] for p in pres.values()], 0.4, label="top-1 replay")
    ax.set_yticks(y, names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(0, 1.05)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return fig


def main(argv=None) -> int:
    args = C.parse_args(Args, argv, __doc__.split("\n")[0])
    name = C.result_name(NAME, args.name)
    preset_ids(args.variants)  # fail on an unknown preset before any work
    res = run(args)
    md, figs = report(args, res)
    C.write_outputs(name, args, res, md, figs, C.command_line("benchmarks.ablations", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
