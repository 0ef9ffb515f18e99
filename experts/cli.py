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
import dataclasses
import shlex
import sys
from collections.abc import Sequence

from asp_gym.cli_args import add_dataclass_arguments, dataclass_from_arguments, field_help

__all__ = ["register", "main", "generation_config_from_args", "resume_command"]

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


def resume_command(path: str, num: int, config, progress: bool = True) -> str:
    """The ``asp-gym generate ... --resume`` command line that continues a generation of ``num``
    assemblies with ``config`` into ``path`` (flags only for fields that differ from the defaults)."""
    from experts.generate import GenerationConfig

    default = GenerationConfig()
    argv = ["asp-gym", "generate", str(path), "--num", str(num)]
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if f.name == "generator_params" or value == getattr(default, f.name):
            continue
        flag = "--" + f.name.replace("_", "-")
        if value is None:
            argv += [flag, "none"]
        elif isinstance(value, tuple):
            argv += [flag, *(f"{v:g}" if isinstance(v, float) else str(v) for v in value)]
        else:
            argv += [flag, str(value)]
    if not progress:
        argv.append("--no-progress")
    return shlex.join([*argv, "--resume"])


def _generate(args: argparse.Namespace) -> int:
    from asp_gym.errors import Interrupted
    from asp_gym.files import check_output_dir
    from experts.generate import GenerationInterrupted, generate_dataset

    config = generation_config_from_args(args)
    check_output_dir(args.path, "dataset directory")  # an OutputPathError (exit 6), before any work
    try:
        res = generate_dataset(args.path, args.num, config, resume=args.resume, progress=args.progress,
                               max_new_shards=args.max_new_shards)
    except GenerationInterrupted as exc:
        r = exc.result
        raise Interrupted(f"stopped by a signal: {r.shards_done} of {r.num_shards} shards ({r.num_records} "
                          f"assemblies) are finished and kept in {r.path}; continue with: "
                          f"{resume_command(args.path, args.num, config, args.progress)}", exc.signum) from None
    share = res.num_feasible / res.num_records if res.num_records else 0.0
    print(
        f"{res.path}: {res.num_records} assemblies ({res.num_feasible} feasible, {res.num_infeasible} infeasible, "
        f"{share:.1%} feasible) in {res.shards_done}/{res.num_shards} shards; {res.draws} natural draws; "
        f"this run: {res.shards_generated} shards in {res.elapsed_s:.1f} s"
        + ("" if res.complete else " (incomplete: continue with --resume)")
    )
    return 0


def _stats(args: argparse.Namespace) -> int:
    from experts.manifest import read_manifest
    from experts.stats import check_card_dir, write_card

    read_manifest(args.path)  # a dataset directory (DatasetError otherwise), before any work
    out = check_card_dir(args.path, args.out)  # PATH/card, or a directory outside the dataset
    card = write_card(args.path, out)
    print(f"wrote {card}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``generate`` and ``dataset-stats`` subcommands (each sets ``func``)."""
    from experts.generate import GenerationConfig

    g = subparsers.add_parser(
        "generate", help="generate an expert-labelled assembly dataset",
        description="Generate random assemblies, label them with the exact expert, and write them in atomic, "
                    "resumable shards (see experts/generate.py; the format is in experts/dataset_format.py). "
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
    """Run one of this module's subcommands; returns the exit status (a user error is one line
    ``asp-gym <command>: error: ...`` with the status of its class, see :func:`asp_gym.cli.run`)."""
    from asp_gym.cli import run

    parser = argparse.ArgumentParser(prog="asp-gym", description="expert dataset tools")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    return run(parser, argv)


if __name__ == "__main__":
    sys.exit(main())
