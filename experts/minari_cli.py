"""``asp-gym export-minari``: expert episodes of a dataset as a Minari dataset.

The top-level ``asp-gym`` command adds it with :func:`register`::

    asp-gym export-minari runs/data/asp20k asp_gym/expert-v0 --sequences-per-assembly 4
    MINARI_DATASETS_PATH=runs/minari asp-gym export-minari runs/data/asp20k asp_gym/expert-v0

See :func:`experts.minari_export.export_minari` (help texts come from its docstring).
"""

from __future__ import annotations

import argparse

__all__ = ["register"]


def _export(args: argparse.Namespace) -> int:
    from experts.minari_export import export_minari

    ds = export_minari(args.dataset, args.dataset_id, sequences_per_assembly=args.sequences_per_assembly,
                       seed=args.seed, workspace_features=args.workspace_features, author=args.author,
                       author_email=args.author_email, code_permalink=args.code_permalink,
                       description=args.description, progress=args.progress)
    print(f"{ds.id}: {ds.total_episodes} episodes, {ds.total_steps} steps, written to {ds.spec.data_path}; "
          f"read it with minari.load_dataset({ds.id!r})")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``export-minari`` subcommand (sets ``func``)."""
    from asp_gym.cli_args import field_help
    from experts.minari_export import export_minari

    helps = field_help(export_minari)
    p = subparsers.add_parser(
        "export-minari", help="write a dataset's expert episodes as a Minari dataset (offline RL / imitation)",
        description="Replay expert orders of every feasible assembly of an expert dataset through "
                    "AssemblySeq-v0 and write the episodes (observations, actions, rewards, terminations, "
                    "truncations, infos with the action mask) as a Minari dataset, with the env spec. It goes "
                    "to Minari's datasets root: $MINARI_DATASETS_PATH, or ~/.minari/datasets. Needs "
                    "pip install 'asp-gym[minari]'.")
    p.add_argument("dataset", help="expert dataset directory (asp-gym generate)")
    p.add_argument("dataset_id", help=helps["dataset_id"])
    p.add_argument("--sequences-per-assembly", type=int, default=1,
                   help=helps["sequences_per_assembly"] + " (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help=helps["seed"] + " (default: %(default)s)")
    p.add_argument("--workspace-features", action=argparse.BooleanOptionalAction, default=False,
                   help=helps["workspace_features"] + " (default: %(default)s)")
    for name in ("author", "author_email", "code_permalink", "description"):
        p.add_argument("--" + name.replace("_", "-"), default=None, help=helps[name])
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="show a progress bar on stderr (default: %(default)s)")
    p.set_defaults(func=_export)
