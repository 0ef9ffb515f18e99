"""``asp-gym benchmark``: score any policy with :func:`agents.benchmark` and print the table::

    asp-gym benchmark --policy mypkg.policies:make_policy --suite flat-v0 --splits test test-large
    asp-gym benchmark --policy mypkg.policies:FirstValidPart --dataset runs/data/tiny --out bench.json

``--policy pkg.module:name`` names a factory ``f() -> policy`` (a class with ``act(obs, info)`` is one), a
trainer ``f(train_records, val_records[, seed=...]) -> policy`` or a policy object; the module must be
importable (installed, or on ``PYTHONPATH``). ``--out`` writes the result as JSON (atomically), with the
command that produced it.
"""

from __future__ import annotations

import importlib
import shlex

__all__ = ["register", "load_policy_spec", "cmd_benchmark"]


def load_policy_spec(spec: str):
    """The object that ``spec`` (``pkg.module:name``) names; ValueError in one line for a malformed spec, a
    missing module or attribute, or an object that is neither a policy nor callable."""
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr or ":" in attr:
        raise ValueError(f"--policy {spec!r}: expected pkg.module:name, e.g. mypkg.policies:make_policy")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name) and module_name[len(exc.name):len(exc.name) + 1] in ("", "."):
            raise ValueError(f"--policy {spec}: no module named {module_name!r}; install it or put its directory "
                             "on PYTHONPATH") from None
        raise ValueError(f"--policy {spec}: importing {module_name} failed: {exc}") from None
    except ImportError as exc:
        raise ValueError(f"--policy {spec}: importing {module_name} failed: {exc}") from None
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"--policy {spec}: module {module_name} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj) and not callable(getattr(obj, "act", None)):
        raise ValueError(f"--policy {spec}: {attr} (a {type(obj).__name__} value) is not a policy (act(obs, info)), "
                         "a factory or a trainer")
    return obj


def register(sub) -> None:
    """Add the ``benchmark`` command to the ``asp-gym`` subparsers ``sub``."""
    import argparse

    from agents.benchmark_config import MODES
    from asp_gym.cli_args import float_in, int_at_least

    b = sub.add_parser("benchmark", help="score any policy: greedy, model-only search, oracle search, control",
                       description="Score a policy (a factory, a trainer or a policy object named pkg.module:name) "
                                   "on a benchmark suite's splits or on a dataset: greedy, model-only search (the "
                                   "policy's own probabilities and validity, no env table), oracle search "
                                   "(PRIVILEGED: the env's table) and the masked-random + oracle search control, "
                                   "with 95%% intervals.")
    b.add_argument("--policy", required=True, help="pkg.module:name of a factory, trainer or policy")
    src = b.add_mutually_exclusive_group()
    src.add_argument("--suite", default="flat-v0", help="benchmark suite (default: %(default)s)")
    src.add_argument("--dataset", default=None, help="a dataset directory instead of a suite (one split)")
    b.add_argument("--splits", nargs="+", default=["test"], help="splits to score (default: %(default)s)")
    b.add_argument("--out", default=None, help="write the result as JSON to this file")
    b.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES), help="modes (default: all)")
    b.add_argument("--no-control", dest="control", action="store_false", help="skip the masked-random control")
    b.add_argument("--seeds", nargs="+", type=int_at_least(0), default=[0, 1, 2],
                   help="training seeds of a trainer (default: %(default)s)")
    b.add_argument("--episode-seed", type=int_at_least(0), default=0, help="first episode seed (default: 0)")
    b.add_argument("--max-assemblies", type=int_at_least(1), default=None, help="records per split (default: all)")
    b.add_argument("--time-budget-ms", type=float_in(1e-3, 3.6e6), default=50.0,
                   help="search time per episode [ms] (default: %(default)s)")
    b.add_argument("--own-threshold", type=float_in(0.0, 1.0), default=0.5,
                   help="model-only search without a validity model: steps with own probability >= this "
                        "(default: %(default)s)")
    b.add_argument("--name", default=None, help="the agent's name in the table (default: from the policy)")
    b.add_argument("--progress", action=argparse.BooleanOptionalAction, default=False,
                   help="progress bars on stderr (default: %(default)s)")
    b.set_defaults(func=cmd_benchmark)


def _command(args) -> str:
    """The canonical command line of ``args`` (every option written out)."""
    words = ["asp-gym", "benchmark", "--policy", args.policy]
    words += ["--dataset", args.dataset] if args.dataset is not None else ["--suite", args.suite]
    words += ["--splits", *args.splits, "--modes", *args.modes, "--seeds", *map(str, args.seeds),
              "--episode-seed", str(args.episode_seed), "--time-budget-ms", repr(args.time_budget_ms),
              "--own-threshold", repr(args.own_threshold)]
    words += [] if args.control else ["--no-control"]
    words += [] if args.max_assemblies is None else ["--max-assemblies", str(args.max_assemblies)]
    words += [] if args.name is None else ["--name", args.name]
    words += [] if args.out is None else ["--out", args.out]
    return shlex.join(words)


def cmd_benchmark(args) -> int:
    import dataclasses

    from agents.benchmark_config import BenchmarkConfig
    from agents.benchmark_runner import benchmark
    from agents.search_agent import DEFAULT_AGENT_SEARCH
    from asp_gym.files import atomic_write, check_output_file

    out = None if args.out is None else check_output_file(args.out, "benchmark result", suffixes=(".json",),
                                                           inputs=[args.dataset])
    obj = load_policy_spec(args.policy)
    search = dataclasses.replace(DEFAULT_AGENT_SEARCH, time_budget_s=args.time_budget_ms / 1000.0)
    config = BenchmarkConfig(modes=tuple(args.modes), control=args.control, seeds=tuple(args.seeds),
                             episode_seed=args.episode_seed, search=search, own_threshold=args.own_threshold,
                             max_assemblies=args.max_assemblies, name=args.name, progress=args.progress)
    res = benchmark(obj, args.suite, tuple(args.splits), config=config, records=args.dataset)
    res = dataclasses.replace(res, meta={**res.meta, "command": _command(args)})
    print(res.markdown(), end="")
    if out is not None:
        atomic_write(out, res.to_json().encode())
        print(f"wrote {out}")
    return 0
