"""``asp-gym feasibility fit|score``: fit a feasibility scorer on a dataset, score assemblies with it.

    asp-gym feasibility fit runs/data/default20k --out runs/feasibility.pt            # best measured
    asp-gym feasibility fit runs/data/default20k --out runs/flow.pt --method flow --vectors latent --network thesis
    asp-gym feasibility fit runs/data/default20k --out runs/binary.pt --method set_size --set-size-binary
    asp-gym feasibility score runs/feasibility.pt assembly.json [more.json ...]
    asp-gym feasibility score runs/feasibility.pt --dataset runs/data/natural2k --max-assemblies 500
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agents.feasibility.config import VECTOR_KINDS, FeasibilityConfig, FlowConfig, OCSVMConfig, SetSizeConfig
from agents.validity_model import ValidityModelConfig
from asp_gym.cli_args import add_dataclass_arguments, dataclass_changes
from asp_gym.overrides import with_changes

__all__ = ["register"]

_NESTED = {"flow": (FlowConfig, "flow_", "flow only: the flow"),
           "ocsvm": (OCSVMConfig, "ocsvm_", "ocsvm only: the one-class SVM"),
           "set_size": (SetSizeConfig, "set_size_", "set_size only"),
           "validity_model": (ValidityModelConfig, "validity_", "the learned validity model")}
"""The nested configurations of FeasibilityConfig: their flags' prefix and the title of their group."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``feasibility`` subcommand (``fit`` and ``score``)."""
    p = subparsers.add_parser("feasibility", help="fit a feasibility scorer / score assemblies with one",
                              description="Predict whether the robot can complete an assembly, from models "
                                          "fitted on feasible assemblies (thesis Sec. 4.5).")
    sub = p.add_subparsers(dest="feasibility_command", metavar="ACTION", required=True)
    f = sub.add_parser("fit", help="fit a scorer on a dataset and save it",
                       description="Fit a feasibility scorer (default: the best measured for the dataset's "
                                   "level: the learned validity model, flat or 3D) on a dataset's records and "
                                   "save it.")
    f.add_argument("dataset", help="dataset directory (asp-gym generate)")
    f.add_argument("--out", default="runs/feasibility/scorer.pt", help="scorer file (default: %(default)s)")
    f.add_argument("--max-assemblies", type=int, default=None, help="use at most this many records")
    f.add_argument("--seed", type=int, default=0, help="seed of the split, networks and flow (default: 0)")
    g = f.add_argument_group("scorer (FeasibilityConfig)")
    add_dataclass_arguments(g, FeasibilityConfig, exclude=_NESTED, only_given=True)  # preset: the level's defaults
    g.add_argument("--input", dest="vectors", choices=VECTOR_KINDS, default=argparse.SUPPRESS,
                   help="the former name of --vectors")
    for name, (cls, prefix, title) in _NESTED.items():
        g = f.add_argument_group(f"{title} (FeasibilityConfig.{name}, {cls.__name__})")
        add_dataclass_arguments(g, cls, prefix=prefix, only_given=True)
        if name == "set_size":
            g.add_argument("--binary", dest="set_size_binary", action=argparse.BooleanOptionalAction,
                           default=argparse.SUPPRESS, help="the former name of --set-size-binary")
    f.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="progress bars on stderr (default: %(default)s)")
    f.set_defaults(func=cmd_fit)

    s = sub.add_parser("score", help="score assembly files or a dataset's records with a saved scorer")
    s.add_argument("scorer", help="scorer file (asp-gym feasibility fit)")
    s.add_argument("assemblies", nargs="*", help="assembly JSON files")
    s.add_argument("--dataset", default=None, help="score this dataset's records (and report ROC AUC)")
    s.add_argument("--max-assemblies", type=int, default=None, help="score at most this many records")
    s.add_argument("--max-states", type=int, default=None,
                   help="budget of the best sequence score's search, in states per assembly (default: the "
                        "scorer's); above it the score is a lower bound")
    s.add_argument("--json", action="store_true", help="print JSON lines")
    s.set_defaults(func=cmd_score)


def cmd_fit(args) -> int:
    import experts
    from agents.checkpoint import check_output_file
    from agents.feasibility.fit import fit_feasibility
    from agents.train import dataset_level

    out = check_output_file(args.out, "feasibility scorer", inputs=[args.dataset])  # before any work
    if args.max_assemblies is not None and args.max_assemblies < 1:
        raise ValueError(f"--max-assemblies {args.max_assemblies}: must be >= 1")
    config_from_arguments(args)  # the flags checked before the dataset is read
    data = experts.load_dataset(args.dataset)
    if args.max_assemblies is not None:
        data = data[: args.max_assemblies]
    cfg = config_from_arguments(args, dataset_level(data))  # the defaults of the records' level
    scorer = fit_feasibility(data, config=cfg, seed=args.seed, progress=args.progress)
    scorer.save(out)
    v = scorer.threshold_info["validation"]
    ti = scorer.train_info
    print(f"fitted {scorer.name} for robot {scorer.robot.name!r} on {ti['train_feasible']} feasible "
          f"assemblies in {ti['wall_seconds']:.1f} s; threshold {scorer.threshold:.4g} ({cfg.threshold_rule} "
          f"rule) keeps {v['feasible_kept']:.1%} of {ti['val_feasible']} held-out feasible assemblies; wrote {out}")
    return 0


def config_from_arguments(args: argparse.Namespace, level: str = "flat") -> FeasibilityConfig:
    """The FeasibilityConfig of the parsed ``fit`` flags: their values as changes of the defaults of
    ``level`` (:func:`~agents.feasibility.fit.default_config`), nested ones by group, applied by the one
    override rule (:func:`asp_gym.with_changes`)."""
    from agents.feasibility.fit import default_config

    changes = dataclass_changes(FeasibilityConfig, args, exclude=_NESTED)
    for name, (cls, prefix, _) in _NESTED.items():
        changes[name] = dataclass_changes(cls, args, prefix=prefix)
    return with_changes(default_config(level), changes, where="asp-gym feasibility fit")


def cmd_score(args) -> int:
    from agents.feasibility.scorer import MAX_SEARCH_STATES, FeasibilityScorer
    from agents.metrics import roc_auc
    from asp_gym.assembly import Assembly

    if not args.assemblies and args.dataset is None:
        raise ValueError("give assembly JSON files or --dataset DIR to score")
    if args.max_assemblies is not None and args.max_assemblies < 1:
        raise ValueError(f"--max-assemblies {args.max_assemblies}: must be >= 1")
    if args.max_states is not None and not 1 <= args.max_states <= MAX_SEARCH_STATES:
        raise ValueError(f"--max-states {args.max_states}: must be in [1, {MAX_SEARCH_STATES}]")
    scorer = FeasibilityScorer.load(args.scorer)
    if args.max_states is not None:
        scorer.max_states = args.max_states
    items: list[tuple[str, Assembly, bool | None]] = []
    for name in args.assemblies:
        path = Path(name)
        if path.is_dir():
            raise ValueError(f"{path}: is a directory, not an assembly JSON file (use --dataset for a dataset)")
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise ValueError(f"{path}: not UTF-8 text; an assembly file is JSON") from None
        try:
            items.append((name, Assembly.from_json(text), None))
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
    if args.dataset is not None:
        import experts

        data = experts.load_dataset(args.dataset)
        if data.robot is not None:  # scores of another robot's assemblies mean nothing
            scorer.check_robot(data.robot, where=f"dataset {args.dataset}")
        if args.max_assemblies is not None:
            data = data[: args.max_assemblies]
        items += [(r.source, r.assembly, bool(r.feasible)) for r in data]
    scores = scorer.scores([a for _, a, _ in items])
    for (name, _, label), sc in zip(items, scores, strict=True):
        pred = bool(sc >= scorer.threshold)
        if args.json:
            print(json.dumps({"source": name, "score": float(sc), "feasible_predicted": pred,
                              "feasible": label}))
        elif args.dataset is None:
            print(f"{name}: score {sc:.4g} -> {'feasible' if pred else 'infeasible'} "
                  f"(threshold {scorer.threshold:.4g}, {scorer.name})")
    labelled = [(lab, sc) for (_, _, lab), sc in zip(items, scores, strict=True) if lab is not None]
    if labelled and not args.json:
        y = [int(lab) for lab, _ in labelled]
        s = [sc for _, sc in labelled]
        kept = [sc >= scorer.threshold for lab, sc in labelled if lab]
        rej = [sc < scorer.threshold for lab, sc in labelled if not lab]
        print(f"{args.dataset}: {len(labelled)} assemblies ({sum(y)} feasible); ROC AUC {roc_auc(y, s):.4f}; "
              f"feasible kept {sum(kept)}/{len(kept)}, infeasible rejected {sum(rej)}/{len(rej)} "
              f"at threshold {scorer.threshold:.4g} ({scorer.name})")
    return 0
