"""``asp-gym suite``: load (on first use, generate) the splits of a benchmark suite and say what they hold.

The top-level ``asp-gym`` command adds it with :func:`register`::

    asp-gym suite flat-v0 test                     # generate/cache, check the hash, print a summary
    asp-gym suite flat-v0 test --split-cards runs/cards --minari
    asp-gym suite flat-v0 --print-hash             # maintainers: the hashes of every split, as JSON
    asp-gym suite flat-v0 --card experts/suite_data/flat-v0.md

See :mod:`experts.suites` (loading, the cache) and :mod:`experts.suite_specs` (what a suite is).
"""

from __future__ import annotations

import argparse
import json

__all__ = ["register"]


def _summary(suite, split: str, ds) -> str:
    """One line on a loaded split (load_suite has checked its content hash against the spec's)."""
    feas = sum(r.feasible for r in ds)
    sizes = sorted({r.num_parts for r in ds})
    robot = ds.manifest["params"]["robot"]
    return (f"{suite.name}/{split}: {len(ds)} assemblies ({feas} feasible, {len(ds) - feas} infeasible), "
            f"{sizes[0]}-{sizes[-1]} parts, robot {robot}, sha256 {suite.split(split).sha256} (matches the spec), "
            f"cached in {ds.path}")


def _suite(args: argparse.Namespace) -> int:
    from experts.suite_specs import get_suite
    from experts.suites import load_suite, split_hashes

    suite = get_suite(args.suite)  # ValueError (exit 2) for an unknown suite
    for split in args.splits:
        suite.split(split)  # every name checked before any work
    if args.card is not None:
        from experts.suite_card import write_suite_card

        print(f"wrote {write_suite_card(suite, args.card)}")
    if args.print_hash:
        hashes = {sp: split_hashes(suite, sp, root=args.root, workers=args.workers, progress=args.progress)
                  for sp in (args.splits or list(suite.splits))}
        print(json.dumps(hashes, indent=2))
        return 0
    if not args.splits and args.card is None:
        raise ValueError(f"suite {suite.name}: name a split to load ({', '.join(suite.splits)}), or pass "
                         "--print-hash or --card")
    for split in args.splits:
        ds = load_suite(suite, split, root=args.root, workers=args.workers, progress=args.progress)
        print(_summary(suite, split, ds))
        if args.split_cards is not None:
            from pathlib import Path

            from experts.stats import write_card

            print(f"wrote {write_card(ds, Path(args.split_cards) / split)}")
        if args.minari:
            from experts.suites import export_suite_minari

            m = export_suite_minari(suite, split, root=args.root, progress=args.progress)
            print(f"{m.id}: {m.total_episodes} episodes, {m.total_steps} steps; read it with "
                  f"minari.load_dataset({m.id!r})")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``suite`` subcommand (sets ``func``)."""
    from asp_gym.cli_args import int_at_least

    p = subparsers.add_parser(
        "suite", help="load a split of a named, versioned benchmark suite (generated and cached on first use)",
        description="Load splits of a benchmark suite (e.g. flat-v0: train, val, test, test-large, test-robot, "
                    "test-infeasible). A split is generated from its reserved seed on first use into the cache "
                    "(--root, else $XDG_CACHE_HOME/asp_gym/suites or ~/.cache/asp_gym/suites), resumably, and "
                    "checked against the content hash committed in experts/suite_data/NAME.json on every load.")
    p.add_argument("suite", help="suite name (e.g. flat-v0) or the path of a suite spec *.json")
    p.add_argument("splits", nargs="*", metavar="SPLIT", help="splits to load (with --print-hash: default all)")
    p.add_argument("--root", default=None, help="cache root (default: $XDG_CACHE_HOME/asp_gym/suites or "
                                                "~/.cache/asp_gym/suites)")
    p.add_argument("--workers", type=int_at_least(1), default=None,
                   help="worker processes for a generation (default: all cores; the data do not change)")
    p.add_argument("--print-hash", action="store_true",
                   help="maintainers: generate the splits and print their content hashes as JSON for the spec "
                        "file, without checking the committed ones")
    p.add_argument("--card", default=None, metavar="FILE.md", help="write the suite card (from the spec) to FILE.md")
    p.add_argument("--split-cards", default=None, metavar="DIR",
                   help="write each loaded split's dataset card (asp-gym dataset-stats) to DIR/SPLIT")
    p.add_argument("--minari", action="store_true",
                   help="export each loaded split's expert episodes as a Minari dataset (asp_gym/STEM-SPLIT-vN)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="show progress bars on stderr (default: %(default)s)")
    p.set_defaults(func=_suite)
