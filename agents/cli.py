"""The ``asp-gym`` command: subcommands of every layer in one parser.

``asp_gym.cli.register`` adds the environment's subcommands (``sample``, ``check``, ``render``,
``env-demo``), ``experts.cli.register`` the dataset ones (``generate``, ``dataset-stats``), and this module
``train``, ``plan``, ``evaluate`` and ``demo``. Their options are the fields of the configuration
dataclasses (:class:`~agents.train.TrainConfig`, :class:`~agents.model.NetworkConfig`,
:class:`~agents.features.FeatureConfig`, :class:`~agents.validity_model.ValidityModelConfig`,
:class:`~agents.search.SearchConfig`, :class:`~agents.demo.DemoConfig`), mapped by
:mod:`asp_gym.cli_args`::

    asp-gym generate runs/data/default20k --num 20000
    asp-gym train runs/data/default20k --out runs/bc/model.pt              # the defaults: best measured
    asp-gym train runs/data/default20k --out runs/bc/thesis.pt --variant thesis --no-validity
    asp-gym plan runs/bc/model.pt assembly.json --top 5
    asp-gym evaluate runs/bc/model.pt --dataset runs/data/default20k --max-assemblies 500
    asp-gym demo                      # generate a small dataset, train, plan, evaluate, write a GIF

A user error prints one line ``asp-gym COMMAND: error: ...`` and exits with the status of its class (2 a
bad argument, 3 a bad input file, 4 a dataset, 5 a checkpoint, 6 an output path, 7 a busy dataset, 8 no
rendering; see :mod:`asp_gym.errors`, :mod:`experts.errors`, :mod:`agents.errors`); a usage error is one
line with a hint at ``--help``; Ctrl-C prints one line and exits 130, also while the modules load (this
module's top imports only what the interpreter has loaded: keep it so, the heavy imports belong in the
functions); ``--debug`` shows the traceback instead. This holds for every subcommand registered in
:func:`build_parser`, since :func:`main` runs them all through :func:`asp_gym.cli.run`. Arguments and
output paths are checked before a dataset or checkpoint is loaded.
"""

from __future__ import annotations

# Only modules the interpreter has already loaded: a Ctrl-C is handled from the first line of main() on.
import os
import signal
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse
    from collections.abc import Sequence

__all__ = ["main", "build_parser"]

_TRAIN_EXCLUDE = ("progress",)


def build_parser() -> argparse.ArgumentParser:
    """The ``asp-gym`` parser with every layer's subcommands (this imports the heavy modules)."""
    import argparse

    import agents.benchmark_cli
    import agents.feasibility.cli
    import agents.rl.cli
    import asp_gym.cli
    import experts.cli
    import experts.explain_cli
    import experts.minari_cli
    import experts.suites_cli

    parser = argparse.ArgumentParser(prog="asp-gym", description="Learned robotic assembly sequence planning.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    asp_gym.cli.register(sub)
    experts.cli.register(sub)
    experts.explain_cli.register(sub)
    experts.minari_cli.register(sub)
    experts.suites_cli.register(sub)
    agents.feasibility.cli.register(sub)
    agents.rl.cli.register(sub)
    agents.benchmark_cli.register(sub)
    _register_agents(sub)
    return parser


def _register_agents(sub) -> None:
    import argparse

    from agents.demo import DemoConfig
    from agents.features import FeatureConfig
    from agents.model_config import VARIANTS, NetworkConfig
    from agents.search import SearchConfig
    from agents.train_config import TrainConfig
    from agents.validity_model import ValidityModelConfig
    from asp_gym.cli_args import add_dataclass_arguments, int_at_least

    t = sub.add_parser("train", help="behaviour-clone the expert (network + learned validity model)",
                       description="Train a policy on an expert dataset and save a checkpoint. The defaults are "
                                   "the best measured configuration (the relational network and the learned "
                                   "validity model); --variant thesis --no-validity reproduces the thesis.")
    t.add_argument("dataset", help="dataset directory (asp-gym generate)")
    t.add_argument("--out", default="runs/bc/model.pt", help="checkpoint file (default: %(default)s)")
    t.add_argument("--max-assemblies", type=int_at_least(1), default=None, help="use at most this many records")
    t.add_argument("--variant", choices=VARIANTS, default="relational",
                   help="named network configuration (default: %(default)s); the network flags below change it")
    g = t.add_argument_group("training (TrainConfig)")
    add_dataclass_arguments(g, TrainConfig, exclude=_TRAIN_EXCLUDE)
    g = t.add_argument_group("network (NetworkConfig; unset flags keep the variant's values)")
    add_dataclass_arguments(g, NetworkConfig, exclude=("features",), only_given=True)
    add_dataclass_arguments(g, FeatureConfig, only_given=True)
    g = t.add_argument_group("learned validity model (ValidityModelConfig)")
    g.add_argument("--validity", action=argparse.BooleanOptionalAction, default=None,
                   help="fit the level's learned validity model and plan with it (default: on; on frames3d the 3D "
                        "model, given the stability rule; the --validity-* flags it shares apply)")
    add_dataclass_arguments(g, ValidityModelConfig, prefix="validity_", only_given=True)  # unset: the level model's
    g = t.add_argument_group("planner stored in the checkpoint (SearchConfig)")
    add_dataclass_arguments(g, SearchConfig, only_given=True)
    t.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="progress bars on stderr (default: %(default)s)")
    t.set_defaults(func=cmd_train)

    p = sub.add_parser("plan", help="plan assembly sequences with a trained checkpoint (Algorithm 1)")
    p.add_argument("checkpoint", help="checkpoint file (asp-gym train)")
    p.add_argument("assembly", help="assembly JSON file")
    g = p.add_argument_group("planner (SearchConfig; unset flags keep the checkpoint's)")
    add_dataclass_arguments(g, SearchConfig, only_given=True)
    p.add_argument("--top", type=int_at_least(0), default=5, help="sequences to print (default: %(default)s)")
    p.add_argument("--replay", action="store_true", help="replay the top sequence in AssemblySeq-v0")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_plan)

    e = sub.add_parser("evaluate", help="evaluate a checkpoint: expert metrics on a dataset, or env episodes")
    e.add_argument("checkpoint", help="checkpoint file")
    e.add_argument("--dataset", default=None, help="labelled dataset: compute the thesis metrics on its records")
    e.add_argument("--max-assemblies", type=int_at_least(1), default=500,
                   help="records to evaluate (default: %(default)s)")
    e.add_argument("--episodes", type=int_at_least(1), default=100,
                   help="env episodes without --dataset (default: %(default)s)")
    e.add_argument("--mode", choices=("plan", "greedy"), default="plan", help="policy mode for episodes")
    e.add_argument("--min-parts", type=int_at_least(1), default=3)
    e.add_argument("--max-parts", type=int_at_least(1), default=7)
    e.add_argument("--seed", type=int, default=0)
    g = e.add_argument_group("planner (SearchConfig; unset flags keep the checkpoint's)")
    add_dataclass_arguments(g, SearchConfig, only_given=True)
    e.set_defaults(func=cmd_evaluate)

    d = sub.add_parser("demo", help="the main job: small dataset -> train_bc defaults -> plan -> evaluate -> GIF",
                       description="Generate a small expert dataset, train the default planner, plan held-out "
                                   "assemblies, print the metrics (every top plan replayed through the env), run "
                                   "the policy in the env and write an animated GIF of one planned sequence.")
    add_dataclass_arguments(d, DemoConfig)
    d.set_defaults(func=cmd_demo)


def _interrupted_while_starting(signum: int, frame) -> None:
    """SIGINT handler while the modules load: one line, exit 130 at once (an exception raised inside an
    import can come out as an ImportError or as a traceback printed by the interpreter)."""
    os.write(2, b"asp-gym: interrupted (Ctrl-C) while starting\n")
    os._exit(128 + int(signal.SIGINT))


def main(argv: Sequence[str] | None = None) -> int:
    """The ``asp-gym`` command; returns the exit status (see the module docstring).

    Ctrl-C while the modules load (several seconds: PyTorch, PyG, MuJoCo) prints one line and exits 130;
    afterwards :func:`asp_gym.cli.run` handles it.
    """
    previous = None
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # a caller's own handler stays
        try:
            previous = signal.signal(signal.SIGINT, _interrupted_while_starting)
        except ValueError:  # not the main thread: signals are not ours to handle
            previous = None
    try:
        parser = build_parser()
        from asp_gym.cli import run
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    return run(parser, argv)


# --------------------------------------------------------------------------------------- commands
def cmd_train(args) -> int:
    import time

    import experts
    from agents.checkpoint import check_output_file
    from agents.features import FeatureConfig
    from agents.model import NetworkConfig, network_config
    from agents.search import SearchConfig
    from agents.train import TrainConfig, train_bc
    from agents.validity_model import ValidityModelConfig
    from agents.validity_model3d import ValidityModel3DConfig
    from asp_gym.cli_args import dataclass_changes
    from asp_gym.overrides import with_changes
    from experts.manifest import read_manifest

    out = check_output_file(args.out, "checkpoint", inputs=[args.dataset])  # before any work; not into the data
    where = "asp-gym train"
    tc = with_changes(TrainConfig(), {**dataclass_changes(TrainConfig, args, exclude=_TRAIN_EXCLUDE),
                                      "progress": args.progress}, where=where)
    feature_changes = dataclass_changes(FeatureConfig, args)
    nc = network_config(args.variant, **dataclass_changes(NetworkConfig, args, exclude=("features",)),
                        features=feature_changes)  # checks the flags before any work
    search = with_changes(SearchConfig(), dataclass_changes(SearchConfig, args), where=where)
    params = read_manifest(args.dataset).get("params")  # a dataset directory (DatasetError otherwise)
    level = params.get("level", "flat") if isinstance(params, dict) else "flat"
    if "level" not in feature_changes and level != nc.features.level:  # the dataset's level unless --level
        nc = network_config(args.variant, **dataclass_changes(NetworkConfig, args, exclude=("features",)),
                            features={**feature_changes, "level": level})
    vcls = ValidityModel3DConfig if nc.features.level == "frames3d" else ValidityModelConfig  # the level's model
    vc = False if args.validity is False else with_changes(
        vcls(), dataclass_changes(ValidityModelConfig, args, prefix="validity_"), where=where)
    data = experts.load_dataset(args.dataset)
    if args.max_assemblies is not None:
        data = data[: args.max_assemblies]
    t0 = time.perf_counter()
    pol = train_bc(data, network=nc, train=tc, validity=vc, search=search)
    pol.save(out, meta={"dataset": str(args.dataset)})
    info = pol.train_info
    print(f"trained the {nc.variant} network ({pol.model.num_parameters():,} parameters) for robot "
          f"{pol.robot.name!r} on {info['num_train_samples']} states of {info['num_train_assemblies']} "
          f"assemblies: {len(info['history'])} epochs ({info['stopped']}), best val loss {info['best_val_loss']}, "
          f"{time.perf_counter() - t0:.1f} s")
    if pol.validity is not None:
        vi = info["validity_model"]
        print(f"fitted the validity model on {vi['num_pair_samples']:,} part pairs in {vi['train_seconds']:.1f} s")
    print(f"plans with head {pol.head!r}, threshold {pol.threshold}; wrote {out}")
    return 0


def _search_changes(args, where: str) -> dict:
    """The planner flags given, checked now (as changes of a default SearchConfig), before a checkpoint
    is loaded."""
    from agents.search import SearchConfig
    from asp_gym.cli_args import dataclass_changes
    from asp_gym.overrides import with_changes

    changes = dataclass_changes(SearchConfig, args)
    with_changes(SearchConfig(), changes, where=where)
    return changes


def _load_policy(args, changes: dict, mode: str | None = None):
    """The checkpoint's policy with the planner flags given as changes of its stored search."""
    from agents.bc_policy import BCPolicy

    return BCPolicy.load(args.checkpoint, mode=mode, **changes)


def cmd_plan(args) -> int:
    import json

    from asp_gym.assembly import Assembly

    changes = _search_changes(args, "asp-gym plan")
    a = Assembly.from_file(args.assembly)  # before the checkpoint: a bad file is found first
    pol = _load_policy(args, changes)
    res = pol.plan(a)
    out = {"num_parts": a.num_parts, "head": pol.head, "threshold": pol.threshold, "num_sequences": len(res),
           "elapsed_ms": 1000 * res.elapsed_s, "exhaustive": res.exhaustive, "sequences": [
               {"sequence": list(p.sequence), "score": p.score} for p in res[: args.top]]}
    if args.replay and res:
        import gymnasium as gym

        import asp_gym  # noqa: F401
        from agents.evaluation import replay_sequence

        env = gym.make("AssemblySeq-v0", max_parts=max(7, a.num_parts), robot=pol.robot)
        ok, why = replay_sequence(env, a, res[0].sequence)
        out["replay"] = {"success": ok, "failure": why}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{len(res)} sequences for a {a.num_parts}-part assembly in {out['elapsed_ms']:.1f} ms "
              f"(head {pol.head!r}, threshold {pol.threshold})"
              f"{'' if res.exhaustive else ' (search cut: ' + str(res.stopped_by) + ')'}")
        for p in res[: args.top]:
            print(f"  score {p.score:.4f}  {list(p.sequence)}")
        if "replay" in out:
            print(f"replay of the top sequence: {'success' if out['replay']['success'] else out['replay']['failure']}")
    return 0


def cmd_evaluate(args) -> int:
    changes = _search_changes(args, "asp-gym evaluate")
    if args.dataset:
        import experts
        from agents.demo import report_table
        from agents.evaluation import evaluate_records
        from experts.manifest import read_manifest

        read_manifest(args.dataset)  # a dataset directory, before the checkpoint is loaded
        pol = _load_policy(args, changes)
        data = experts.load_dataset(args.dataset)
        if data.robot is not None:
            pol.check_robot(data.robot, where=f"dataset {args.dataset}")
        data = data.feasible_only()[: args.max_assemblies]
        rep = evaluate_records(pol, data, replay="env", progress=True)
        print(report_table(rep))
        return 0
    import gymnasium as gym

    import asp_gym  # noqa: F401
    from agents.evaluation import evaluate

    if args.min_parts > args.max_parts:
        raise ValueError(f"--min-parts {args.min_parts} > --max-parts {args.max_parts}")
    pol = _load_policy(args, changes, mode=args.mode)
    env = gym.make("AssemblySeq-v0", min_parts=args.min_parts, max_parts=args.max_parts, robot=pol.robot)
    res = evaluate(pol, env, episodes=args.episodes, seed=args.seed)
    print(res.summary())
    return 0


def cmd_demo(args) -> int:
    from agents.demo import DemoConfig, run_demo
    from asp_gym.cli_args import dataclass_from_arguments
    from asp_gym.files import check_output_dir
    from experts.manifest import enclosing_dataset

    config = dataclass_from_arguments(DemoConfig, args)
    # before generating and training; not inside an existing dataset (its checkpoint would be refused)
    check_output_dir(config.out, "demo output directory", inputs=[enclosing_dataset(config.out)])
    run_demo(config)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
