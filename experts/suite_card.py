"""The card of a benchmark suite: a Markdown page written from its spec alone (nothing is generated).

It lists every split's size, seed, robot and base pose, size mix, infeasible share and committed hashes,
and says how to load the splits. The statistics of a split's actual content (size histogram, part-type
mix, order counts, the thesis's Fig. 5.2 plots) are the dataset card of :mod:`experts.stats`, written for
a cached split with ``asp-gym suite NAME SPLIT --split-cards DIR`` or ``asp-gym dataset-stats DIR``. The
shipped cards are ``experts/suite_data/<name>.md``; a test checks they match their specs.
"""

from __future__ import annotations

import os
from pathlib import Path

from experts.suite_specs import RESERVED_SEEDS, Suite, SuiteSplit, get_suite

__all__ = ["suite_card", "write_suite_card"]


def _share(split: SuiteSplit) -> tuple[str, str, str]:
    """(feasible, infeasible, infeasible share) of a split as the card shows them."""
    f = split.config.infeasible_fraction
    if f is None:
        return "natural", "natural", "natural mix"
    n_inf = round(split.num_assemblies * f)
    return f"{split.num_assemblies - n_inf:,}", f"{n_inf:,}", f"{f:.0%}"


def _sizes(split: SuiteSplit) -> str:
    c = split.config
    if c.size_weights is None:
        return f"{c.min_parts}-{c.max_parts}, uniform draws"
    return f"{c.min_parts}-{c.max_parts}, draw weights {', '.join(f'{w:g}' for w in c.size_weights)}"


def _robot(split: SuiteSplit) -> str:
    from asp_gym.sim.robot import get_robot

    r = get_robot(split.config.robot)
    pos = ", ".join(f"{v:g}" for v in r.base_pos_m)
    return f"`{r.name}` at ({pos}) m, yaw {r.base_yaw_deg:g} deg"


def suite_card(suite: str | os.PathLike | Suite) -> str:
    """The Markdown card of ``suite`` (a name, a spec path or a :class:`~experts.suite_specs.Suite`)."""
    s = get_suite(suite)
    lines = [f"# Benchmark suite `{s.name}`", "", s.description, "",
             f"Hashes fixed with asp_gym {s.asp_gym_version or '?'}; every split comes from its own seed in the "
             f"range reserved for suites ({RESERVED_SEEDS.start:,} .. {RESERVED_SEEDS.stop - 1:,}), which "
             "development never uses (see experts/suite_specs.py).", "",
             "| split | assemblies | feasible | infeasible | infeasible share | parts | robot (base pose) "
             "| seed | shard size |",
             "|---|---:|---:|---:|---:|---|---|---:|---:|"]
    for sp in s.splits.values():
        feas, inf, share = _share(sp)
        lines.append(f"| `{sp.name}` | {sp.num_assemblies:,} | {feas} | {inf} | {share} | {_sizes(sp)} "
                     f"| {_robot(sp)} | {sp.config.seed} | {sp.config.shard_size} |")
    lines += ["", "| split | what it is for |", "|---|---|"]
    lines += [f"| `{sp.name}` | {sp.description} |" for sp in s.splits.values()]
    if s.notes:
        lines += ["", s.notes]
    lines += ["", "## Content hashes", "",
              "sha256 over the canonical JSON of every record (assembly and labels) in index order "
              "(experts/suite_hash.py); `experts.load_suite` checks the whole-split hash on every load.", "",
              "| split | sha256 | first shard sha256 |", "|---|---|---|"]
    lines += [f"| `{sp.name}` | `{sp.sha256 or 'not fixed'}` | `{sp.first_shard_sha256 or 'not fixed'}` |"
              for sp in s.splits.values()]
    lines += ["", "## Use", "", "```python", "import experts",
              f'train = experts.load_suite("{s.name}", "train")  # generated on first use, then cached',
              "```", "",
              f"`asp-gym suite {s.name} SPLIT` loads (and on first use generates) a split and prints what it "
              "holds; `--split-cards DIR` writes its dataset card (size mix, part types, Fig. 5.2 plots), "
              f"`--minari` exports its expert episodes as the Minari dataset `asp_gym/"
              f"{s.name.rsplit('-v', 1)[0]}-SPLIT-v{s.name.rsplit('-v', 1)[1]}`.", "",
              f"Written by `asp-gym suite {s.name} --card FILE` from {Path(s.path).name if s.path else 'the spec'}.",
              ""]
    return "\n".join(lines)


def write_suite_card(suite: str | os.PathLike | Suite, path: str | os.PathLike) -> Path:
    """Write :func:`suite_card` to the Markdown file ``path`` (checked first, written atomically)."""
    from asp_gym.files import atomic_write, check_output_file

    text = suite_card(suite)
    out = check_output_file(path, "suite card", suffixes=(".md",))
    atomic_write(out, text.encode("utf-8"))
    return out
