"""``asp-gym rl train|evaluate``: the RL baselines from the command line.

The options of ``rl train`` are the fields of :class:`~agents.rl.RLConfig` (via :mod:`asp_gym.cli_args`)::

    asp-gym rl train runs/data/default20k --algo maskable_ppo --out runs/rl/mppo.pt --total-timesteps 200000
    asp-gym rl train runs/data/default20k --algo maskable_ppo --init-from runs/bc/model.pt --out runs/rl/bc.pt
    asp-gym rl evaluate runs/rl/mppo.pt --dataset runs/data/default20k --split-seed 0
    asp-gym rl evaluate runs/rl/mppo.pt --dataset runs/data/default20k --search --time-budget-ms 50

Training and evaluation use the same seeded split of the dataset's assemblies (``--held-out`` fraction,
``--split-seed``), so ``rl evaluate`` measures the held-out part by default.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

from agents.rl.config import ALGOS, RLConfig
from asp_gym.cli_args import add_dataclass_arguments, dataclass_from_arguments, float_in

__all__ = ["register"]

_EXCLUDE = ("progress",)


def _add_split(p: argparse.ArgumentParser) -> None:
    p.add_argument("--held-out", type=float_in(0.0, 1.0), default=0.1,
                   help="fraction of the dataset's assemblies held out for evaluation (default: %(default)s)")
    p.add_argument("--split-seed", type=int, default=0, help="seed of the train/held-out split (default: %(default)s)")
    p.add_argument("--max-assemblies", type=int, default=None, help="use at most this many records of the dataset")
    p.add_argument("--include-infeasible", action="store_true",
                   help="keep infeasible assemblies (default: feasible ones only)")


def register(sub) -> None:
    """Add the ``rl`` command (``train``, ``evaluate``) to the ``asp-gym`` subparsers ``sub``."""
    rl = sub.add_parser("rl", help="RL baselines (PPO, DQN, MaskablePPO; MLP or graph encoder)",
                        description="Train and evaluate stable-baselines3 RL baselines on AssemblySeq-v0 episodes "
                                    "(AssemblySeq3D-v0 for a frames3d dataset) drawn from an expert dataset (its stored validity tables: no MuJoCo at reset).")
    rsub = rl.add_subparsers(dest="rl_command", metavar="RL_COMMAND")

    t = rsub.add_parser("train", help="train an RL baseline on a dataset's assemblies and save it")
    t.add_argument("dataset", help="dataset directory (asp-gym generate)")
    t.add_argument("--algo", choices=ALGOS, default="maskable_ppo", help="algorithm (default: %(default)s)")
    t.add_argument("--out", default="runs/rl/model.pt", help="policy file (default: %(default)s)")
    t.add_argument("--init-from", default=None, help="BC checkpoint (asp-gym train) whose network starts the graph "
                                                     "extractor")
    _add_split(t)
    g = t.add_argument_group("RL options (RLConfig)")
    add_dataclass_arguments(g, RLConfig, exclude=_EXCLUDE)
    t.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="progress bar on stderr (default: %(default)s)")
    t.set_defaults(func=cmd_train)

    e = rsub.add_parser("evaluate", help="evaluate a trained RL policy on held-out dataset assemblies")
    e.add_argument("policy", help="policy file (asp-gym rl train)")
    e.add_argument("--dataset", required=True, help="dataset directory; the held-out part of the split is evaluated")
    _add_split(e)
    e.add_argument("--all", action="store_true", help="evaluate every record, not only the held-out part")
    e.add_argument("--search", action="store_true",
                   help="act with search: the policy orders a depth-first search pruned by the env's validity table")
    e.add_argument("--time-budget-ms", type=float_in(1e-3, 3.6e6), default=50.0,
                   help="search time per episode [ms], a finite number > 0 (default: %(default)s)")
    e.add_argument("--json", action="store_true", help="print JSON")
    e.set_defaults(func=cmd_evaluate)
    rl.set_defaults(func=lambda args: _need_subcommand(rl))


def _need_subcommand(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def _split(args):
    import experts

    if not 0.0 < args.held_out < 1.0:
        raise ValueError(f"--held-out {args.held_out}: must be in (0, 1)")
    data = experts.load_dataset(args.dataset)
    if not args.include_infeasible:
        if len(data) and not any(r.feasible for r in data):
            raise ValueError(f"{args.dataset}: all {len(data)} records are infeasible, and only feasible ones are used; "
                             "pass --include-infeasible to use them")
        data = data.feasible_only()
    if args.max_assemblies is not None:
        if args.max_assemblies < 2:
            raise ValueError(f"--max-assemblies {args.max_assemblies}: must be >= 2 (a train and a held-out part)")
        data = data[: args.max_assemblies]
    train, test = data.split((1.0 - args.held_out, args.held_out), seed=args.split_seed)
    if not len(train) or not len(test):
        raise ValueError(f"{args.dataset}: {len(data)} records give an empty train or held-out part; use more "
                         "records or another --held-out")
    return train, test


def cmd_train(args) -> int:
    from agents.checkpoint import check_output_file
    from agents.rl.train import load_init_policy, train_rl
    from agents.size_guard import check_rl_config_buffers

    # before any work; never into the dataset, never over the BC checkpoint it starts from
    out = check_output_file(args.out, "RL policy file", inputs=[args.dataset, args.init_from])
    cfg = dataclass_from_arguments(RLConfig, args, exclude=_EXCLUDE, progress=args.progress)
    check_rl_config_buffers(args.algo, cfg.resolved(args.algo))  # a buffer that cannot fit is refused before anything is loaded
    bc = load_init_policy(args.init_from) if args.init_from else None
    train, test = _split(args)
    pol = train_rl(args.algo, train, eval_assemblies=test, init_from=bc, config=cfg, out=out)
    info = pol.train_info
    final = info.get("final_eval", {})
    print(f"trained {args.algo} ({cfg.extractor}{', from BC' if bc else ''}) for {info['timesteps']:,} env steps on "
          f"{len(train):,} assemblies in {info['train_seconds']:.0f} s ({info['steps_per_s']:.0f} steps/s); held-out "
          f"greedy success {final.get('success_rate', float('nan')):.3f} on {final.get('episodes', 0)} assemblies; "
          f"wrote {out}")
    return 0


def cmd_evaluate(args) -> int:
    import gymnasium as gym

    import asp_gym  # noqa: F401
    from agents.evaluation import evaluate
    from agents.rl.evaluation import evaluate_rl
    from agents.rl.policy import RLPolicy
    from agents.search_agent import DEFAULT_AGENT_SEARCH, SearchAgent
    from agents.step_scores import TableMask

    pol = RLPolicy.load(args.policy)
    train, test = _split(args)
    items = list(train) + list(test) if args.all else list(test)
    robot = getattr(test, "robot", None)
    if robot is not None:
        pol.check_robot(robot, where=f"dataset {args.dataset}")
    kw = dict(pol.env_options, robot=pol.robot)
    if args.search:
        env = gym.make(pol.env_id, assemblies=items, **kw)
        agent = SearchAgent(pol, TableMask.from_env(env),
                            search=replace(DEFAULT_AGENT_SEARCH, time_budget_s=args.time_budget_ms / 1e3))
        stats = evaluate(agent, env, assemblies=items)
    else:
        stats = evaluate_rl(pol, items, env_kwargs=kw)
    if args.json:
        print(json.dumps({"episodes": stats.episodes, "success_rate": stats.success_rate,
                          "dead_end_rate": stats.dead_end_rate, "invalid_rate": stats.invalid_rate,
                          "by_size": stats.by_size, "seconds": stats.seconds}, indent=2))
    else:
        print(f"{pol}: {stats.summary()}")
        for n, d in stats.by_size.items():
            print(f"  {n} parts: {d['episodes']} episodes, success {d['success_rate']:.3f}, dead end "
                  f"{d['dead_end_rate']:.3f}, invalid {d['invalid_rate']:.3f}")
    return 0
