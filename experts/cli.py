"""``asp-gym generate`` and ``asp-gym dataset-stats``.

The top-level ``asp-gym`` command adds these with :func:`register`; :func:`main` runs them alone::

    python -m experts.cli generate runs/data/asp20k --num 20000 --workers 2
    python -m experts.cli dataset-stats runs/data/asp20k

The ``generate`` flags other than the path, ``--num``, ``--resume``, ``--progress`` and
``--max-new-shards`` are the fields of :class:`experts.generate.GenerationConfig` (help text from its
docstring), built with :mod:`asp_gym.cli_args`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from asp_gym.cli_args import add_dataclass_arguments, dataclass_from_arguments, field_help

__all__ = ["register", "main", "generation_config_from_args"]

# GenerationConfig fields without a generated flag: size_weights has its own (it also takes the older
# comma-separated form), generator_params is a mapping (Python API only).
_CUSTOM_FIELDS = ("size_weights", "generator_params")


def _weights(text: str) -> list[float]:
    """One ``--size-weights`` value: a number, or several separated by commas."""
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a number or a comma-separated list of numbers") from None


def generation_config_from_args(args: argparse.Namespace):
    """The :class:`~experts.generate.GenerationConfig` of parsed ``generate`` arguments.

    A negative ``--infeasible-fraction`` (the older spelling) means None, the natural mix.

    :raises ValueError: for an invalid field value (the message names the field).
    """
    from experts.generate import GenerationConfig

    frac = args.infeasible_fraction
    if frac is not None and frac < 0:
        frac = None
    weights = None if args.size_weights is None else tuple(x for part in args.size_weights for x in part)
    return dataclass_from_arguments(GenerationConfig, args, exclude=_CUSTOM_FIELDS, infeasible_fraction=frac,
                                    size_weights=weights or None)


def _generate(args: argparse.Namespace) -> int:
    from experts.generate import generate_dataset

    config = generation_config_from_args(args)
    res = generate_dataset(args.path, args.num, config, resume=args.resume, progress=args.progress,
                           max_new_shards=args.max_new_shards)
    share = res.num_feasible / res.num_records if res.num_records else 0.0
    print(
        f"{res.path}: {res.num_records} assemblies ({res.num_feasible} feasible, {res.num_infeasible} infeasible, "
        f"{share:.1%} feasible) in {res.shards_done}/{res.num_shards} shards; {res.draws} natural draws; "
        f"this run: {res.shards_generated} shards in {res.elapsed_s:.1f} s"
        + ("" if res.complete else " (incomplete: continue with --resume)")
    )
    return 0


def _stats(args: argparse.Namespace) -> int:
    from experts.stats import write_card

    card = write_card(args.path, args.out)
    print(f"wrote {card}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``generate`` and ``dataset-stats`` subcommands (each sets ``func``)."""
    from experts.generate import GenerationConfig

    g = subparsers.add_parser(
        "generate", help="generate an expert-labelled assembly dataset",
        description="Generate random assemblies, label them with the exact expert, and write them in atomic, "
                    "resumable shards (see experts/generate.py; the format is in experts/dataset.py). "
                    "--infeasible-fraction none (or a negative value) keeps the generator's natural mix.")
    g.add_argument("path", help="output dataset directory")
    g.add_argument("--num", type=int, default=20_000, help="number of assemblies (default: %(default)s)")
    add_dataclass_arguments(g, GenerationConfig, exclude=_CUSTOM_FIELDS)
    g.add_argument("--size-weights", type=_weights, nargs="+", default=None, metavar="W",
                   help=field_help(GenerationConfig)["size_weights"]
                   + " Space- or comma-separated (default: uniform)")
    g.add_argument("--max-new-shards", type=int, default=None,
                   help="stop after this many new shards (continue later with --resume)")
    g.add_argument("--resume", action="store_true",
                   help="continue an interrupted generation (the other flags must match the first run)")
    g.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="show a progress bar on stderr (default: %(default)s)")
    g.set_defaults(func=_generate)

    s = subparsers.add_parser("dataset-stats", help="write a dataset card (Markdown + Fig. 5.2 plots)")
    s.add_argument("path", help="dataset directory")
    s.add_argument("--out", default=None, help="output directory (default PATH/card)")
    s.set_defaults(func=_stats)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one of this module's subcommands; returns the exit code (2 on a user error: a bad argument or a
    missing, corrupt or mismatched dataset, printed as one line ``asp-gym <command>: error: ...``)."""
    parser = argparse.ArgumentParser(prog="asp-gym", description="expert dataset tools")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, OSError) as exc:  # DatasetError and InvalidRobotError are ValueErrors
        print(f"asp-gym {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
