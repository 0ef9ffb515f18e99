"""The dataset card: a Markdown summary and the plots of the thesis's Fig. 5.2 for an expert dataset.

Panels (one PNG each, plus all five in ``fig5_2.png``):

* (a) ``parts_per_assembly.png``: number of assemblies per size, feasible vs infeasible;
* (b) ``part_type_mix.png``: in feasible assemblies, how many parts of each type an assembly has;
* (c) ``orders_by_size.png``: number of feasible orders (complete sequences) per feasible assembly, by size;
* (d) ``max_distance_by_size.png``: maximal distance between parallel surfaces of different parts [cm], by size;
* (e) ``min_distance_vs_feasibility.png``: minimal non-zero such distance [cm], feasible vs infeasible.

Distances come from :func:`asp_gym.graph.surface_relation_matrix` (parallel face-plane distances in m,
shown in cm as in the thesis's figure; orthogonal pairs and pairs of surfaces of the same part are
excluded).
"""

from __future__ import annotations

import json
import os
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from asp_gym.graph import surface_relation_matrix
from asp_gym.parts import FLAT_PART_TYPES
from experts.dataset import Dataset, load_dataset

__all__ = ["surface_distance_stats", "compute_stats", "write_card", "check_card_dir"]

_CM_PER_M = 100.0  # the card's display unit (the thesis's Fig. 5.2 is in cm)
_TYPE_NAMES = {t: t.name.lower().replace("_", " ") for t in FLAT_PART_TYPES}


def surface_distance_stats(assembly) -> tuple[float, float]:
    """(max, min non-zero) distance [cm] between parallel surfaces of different parts (NaN if none)."""
    rel = surface_relation_matrix(assembly).astype(np.float64)
    part = np.array([s.part for s in assembly.surfaces])
    mask = (part[:, None] != part[None, :]) & (rel >= 0.0)
    d = np.round(rel[mask] * _CM_PER_M, 6)
    if d.size == 0:
        return float("nan"), float("nan")
    nz = d[d > 1e-9]
    return float(d.max()), float(nz.min()) if nz.size else float("nan")


def _summary(values) -> dict[str, float | int | None]:
    v = np.asarray([x for x in values if x == x], dtype=np.float64)  # drop NaN
    if v.size == 0:
        return {"n": 0, "median": None, "min": None, "max": None, "mean": None}
    return {"n": int(v.size), "median": float(np.median(v)), "min": float(v.min()), "max": float(v.max()),
            "mean": float(v.mean())}


def compute_stats(ds: Dataset, *, labels: bool = True) -> dict[str, Any]:
    """Statistics of a dataset as a JSON-ready dict (also the per-record arrays used by the plots under
    ``"_per_record"``).

    :param ds: the dataset.
    :param labels: also solve every record for imitation-sample counts (expert states, failure states).
    """
    n_rec = len(ds)
    sizes = np.array([r.num_parts for r in ds], dtype=np.int64)
    feas = np.array([r.feasible for r in ds], dtype=bool)
    orders = [r.num_sequences for r in ds]
    maxd, mind, type_counts = [], [], []
    for r in ds:
        a = r.assembly
        mx, mn = surface_distance_stats(a)
        maxd.append(mx)
        mind.append(mn)
        c = Counter(int(t) for t in a.part_types)
        type_counts.append([c.get(int(t), 0) for t in FLAT_PART_TYPES])
    maxd, mind = np.array(maxd), np.array(mind)
    type_counts = np.array(type_counts, dtype=np.int64).reshape(n_rec, len(FLAT_PART_TYPES))

    natural: dict[int, list[int]] = defaultdict(lambda: [0, 0])
    for s in ds.manifest.get("shards", []):
        for k, (f, i) in s.get("drawn_by_size", {}).items():
            natural[int(k)][0] += f
            natural[int(k)][1] += i

    by_size = {}
    for n in sorted(set(sizes.tolist())):
        sel = sizes == n
        fo = [o for o, s, f in zip(orders, sizes, feas, strict=True) if s == n and f]
        nat = natural.get(n)
        by_size[n] = {
            "feasible": int((sel & feas).sum()),
            "infeasible": int((sel & ~feas).sum()),
            "natural_feasible_share": (nat[0] / sum(nat)) if nat and sum(nat) else None,
            "orders": _summary(fo),
            "max_distance_cm": _summary(maxd[sel]),
            "min_nonzero_distance_cm": _summary(mind[sel]),
        }
    out: dict[str, Any] = {
        "num_records": n_rec,
        "num_feasible": int(feas.sum()),
        "num_infeasible": int((~feas).sum()),
        "feasible_share": float(feas.mean()) if n_rec else None,
        "by_size": by_size,
        "part_types": {
            cls: {_TYPE_NAMES[t]: int(type_counts[m, j].sum()) for j, t in enumerate(FLAT_PART_TYPES)}
            for cls, m in (("feasible", feas), ("infeasible", ~feas))
        },
        "min_nonzero_distance_cm": {"feasible": _summary(mind[feas]), "infeasible": _summary(mind[~feas])},
        "max_distance_cm": {"feasible": _summary(maxd[feas]), "infeasible": _summary(maxd[~feas])},
    }
    nat_tot = [sum(v[0] for v in natural.values()), sum(v[1] for v in natural.values())]
    out["natural_draws"] = {"feasible": nat_tot[0], "infeasible": nat_tot[1],
                            "feasible_share": nat_tot[0] / sum(nat_tot) if sum(nat_tot) else None}
    if labels:
        exp_states = exp_actions = fail_states = 0
        for r in ds:
            sol = r.solution
            st = sol.expert_states()
            exp_states += len(st)
            exp_actions += sum(sol.expert_action_mask(s).bit_count() for s in st)
            fail_states += len(sol.failure_states()) if not r.feasible else 0
        out["labels"] = {
            "expert_states": exp_states,
            "mean_expert_actions_per_state": exp_actions / exp_states if exp_states else None,
            "failure_states_of_infeasible": fail_states,
        }
    out["_per_record"] = {"sizes": sizes, "feasible": feas, "orders": orders, "max_distance_cm": maxd,
                          "min_nonzero_distance_cm": mind, "type_counts": type_counts}
    return out


# ---------------------------------------------------------------------------------------- plots
_COLORS = {"feasible": "tab:blue", "infeasible": "tab:red"}


def _panel_sizes(ax, pr: dict[str, Any], all_sizes: list[int]) -> None:
    sizes, feas = pr["sizes"], pr["feasible"]
    x = np.arange(len(all_sizes))
    nf = [int(((sizes == n) & feas).sum()) for n in all_sizes]
    ni = [int(((sizes == n) & ~feas).sum()) for n in all_sizes]
    ax.bar(x - 0.2, nf, 0.4, label="feasible", color=_COLORS["feasible"])
    ax.bar(x + 0.2, ni, 0.4, label="infeasible", color=_COLORS["infeasible"])
    ax.set_xticks(x, [str(n) for n in all_sizes])
    ax.set_xlabel("parts per assembly")
    ax.set_ylabel("assemblies")
    ax.set_title("(a) parts per assembly")
    ax.legend()


def _panel_type_mix(ax, pr: dict[str, Any], all_sizes: list[int]) -> None:
    tc = pr["type_counts"][pr["feasible"]]
    kmax = int(tc.max()) if tc.size else 0
    x = np.arange(kmax + 1)
    w = 0.8 / len(FLAT_PART_TYPES)
    for j, t in enumerate(FLAT_PART_TYPES):
        counts = np.bincount(tc[:, j], minlength=kmax + 1) if tc.size else np.zeros(kmax + 1)
        ax.bar(x + (j - 1) * w, counts, w, label=_TYPE_NAMES[t])
    ax.set_xticks(x)
    ax.set_xlabel("parts of the type in the assembly")
    ax.set_ylabel("feasible assemblies")
    ax.set_title("(b) part-type mix (feasible)")
    ax.legend()


def _box(ax, groups, labels) -> None:
    nonempty = [(g, lab) for g, lab in zip(groups, labels, strict=True) if len(g)]
    if nonempty:
        ax.boxplot([g for g, _ in nonempty], tick_labels=[lab for _, lab in nonempty])


def _panel_orders(ax, pr: dict[str, Any], all_sizes: list[int]) -> None:
    sizes, feas, orders = pr["sizes"], pr["feasible"], pr["orders"]
    groups = [np.array([float(o) for o, s, f in zip(orders, sizes, feas, strict=True) if s == n and f])
              for n in all_sizes]
    _box(ax, groups, [str(n) for n in all_sizes])
    ax.set_yscale("log")
    ax.set_xlabel("parts per assembly")
    ax.set_ylabel("feasible orders per assembly")
    ax.set_title("(c) ground-truth sequences by size")


def _panel_max_distance(ax, pr: dict[str, Any], all_sizes: list[int]) -> None:
    d = pr["max_distance_cm"]
    groups = [d[(pr["sizes"] == n) & ~np.isnan(d)] for n in all_sizes]
    _box(ax, groups, [str(n) for n in all_sizes])
    ax.set_xlabel("parts per assembly")
    ax.set_ylabel("max surface distance [cm]")
    ax.set_title("(d) maximal surface distance")


def _panel_min_distance(ax, pr: dict[str, Any], all_sizes: list[int]) -> None:
    # share of each class's assemblies per value (the distances sit on a 1 mm grid, few distinct values)
    d, feas = pr["min_nonzero_distance_cm"], pr["feasible"]
    groups = {"feasible": d[feas & ~np.isnan(d)], "infeasible": d[~feas & ~np.isnan(d)]}
    vals = np.unique(np.round(np.concatenate(list(groups.values())), 1))
    if vals.size and vals.size <= 20:
        x = np.arange(vals.size)
        for off, (cls, g) in zip((-0.2, 0.2), groups.items(), strict=True):
            share = [(np.round(g, 1) == v).mean() if g.size else 0.0 for v in vals]
            ax.bar(x + off, share, 0.4, label=cls, color=_COLORS[cls])
        ax.set_xticks(x, [_fmt(float(v)) for v in vals])
    elif vals.size:
        bins = np.histogram_bin_edges(np.concatenate(list(groups.values())), bins=20)
        for cls, g in groups.items():
            if g.size:
                ax.hist(g, bins=bins, weights=np.full(g.size, 1.0 / g.size), histtype="step", label=cls,
                        color=_COLORS[cls])
    ax.set_xlabel("min non-zero surface distance [cm]")
    ax.set_ylabel("share of the class's assemblies")
    ax.legend()
    ax.set_title("(e) minimal distance vs feasibility")


_PANELS = (("parts_per_assembly.png", _panel_sizes), ("part_type_mix.png", _panel_type_mix),
           ("orders_by_size.png", _panel_orders), ("max_distance_by_size.png", _panel_max_distance),
           ("min_distance_vs_feasibility.png", _panel_min_distance))
"""The thesis's Fig. 5.2 panels (a)-(e): file name, function drawing it on one axis."""


def _plot_panels(st: dict[str, Any], out: Path) -> list[str]:
    """Each panel of :data:`_PANELS` as its own PNG in ``out``, then all five side by side (``fig5_2.png``);
    returns the file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pr = st["_per_record"]
    all_sizes = sorted(set(pr["sizes"].tolist()))
    files = []
    for name, draw in _PANELS:
        fig, ax = plt.subplots(figsize=(5, 3.6), layout="constrained")
        draw(ax, pr, all_sizes)
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        files.append(name)
    fig, axes = plt.subplots(1, 5, figsize=(25, 4.2), layout="constrained")
    for ax, (_, draw) in zip(axes, _PANELS, strict=True):
        draw(ax, pr, all_sizes)
    fig.savefig(out / "fig5_2.png", dpi=90)
    plt.close(fig)
    files.append("fig5_2.png")
    return files


# ---------------------------------------------------------------------------------------- card
def _fmt(x, digits: int = 1) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}f}" if not x.is_integer() else f"{int(x)}"
    return str(x)


def _markdown(st: dict[str, Any], ds: Dataset, files: list[str]) -> str:
    m = ds.manifest
    p = m.get("params", {})
    req = m.get("requested", {})
    lines = [f"# Dataset card: `{ds.path.name if ds.path else 'dataset'}`", ""]
    lines += [
        f"Format `{m.get('format')}` v{m.get('format_version')}, generated by asp_gym "
        f"{m.get('package_version')} for robot `{p.get('robot')}` with seed {p.get('seed')}; "
        f"sizes {p.get('min_parts')}-{p.get('max_parts')} (draw weights {p.get('size_weights')}), "
        f"{m.get('num_shards')} shards of {p.get('shard_size')}.",
        "",
        "## Counts",
        "",
        "| | requested | in dataset |",
        "|---|---:|---:|",
        f"| assemblies | {_fmt(req.get('num_assemblies'))} | {st['num_records']} |",
        f"| feasible | {_fmt(req.get('num_feasible'))} | {st['num_feasible']} |",
        f"| infeasible | {_fmt(req.get('num_infeasible'))} | {st['num_infeasible']} |",
        "",
        f"Feasible share: **{_fmt(100 * st['feasible_share'] if st['feasible_share'] is not None else None)} %**"
        f" (natural mix of the generator before rebalancing: "
        f"{_fmt(100 * st['natural_draws']['feasible_share'] if st['natural_draws']['feasible_share'] is not None else None)}"
        f" % feasible over {st['natural_draws']['feasible'] + st['natural_draws']['infeasible']} draws).",
        "",
        "## By size",
        "",
        "| parts | feasible | infeasible | natural feasible share | orders median | orders min | orders max "
        "| max dist. median [cm] | min non-zero dist. median [cm] |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for n, b in st["by_size"].items():
        nat = b["natural_feasible_share"]
        lines.append(
            f"| {n} | {b['feasible']} | {b['infeasible']} | {_fmt(100 * nat if nat is not None else None)} % "
            f"| {_fmt(b['orders']['median'])} | {_fmt(b['orders']['min'])} | {_fmt(b['orders']['max'])} "
            f"| {_fmt(b['max_distance_cm']['median'])} | {_fmt(b['min_nonzero_distance_cm']['median'])} |"
        )
    lines += ["", "## Part-type mix (parts in all assemblies of the class)", "",
              "| class | " + " | ".join(_TYPE_NAMES[t] for t in FLAT_PART_TYPES) + " |",
              "|---|" + "---:|" * len(FLAT_PART_TYPES)]
    for cls, d in st["part_types"].items():
        lines.append(f"| {cls} | " + " | ".join(str(d[_TYPE_NAMES[t]]) for t in FLAT_PART_TYPES) + " |")
    lines += ["", "## Surface distances [cm] vs feasibility", "",
              "| class | min non-zero: median | min | max | max distance: median | min | max |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    for cls in ("feasible", "infeasible"):
        a, b = st["min_nonzero_distance_cm"][cls], st["max_distance_cm"][cls]
        lines.append(f"| {cls} | {_fmt(a['median'])} | {_fmt(a['min'])} | {_fmt(a['max'])} | {_fmt(b['median'])} "
                     f"| {_fmt(b['min'])} | {_fmt(b['max'])} |")
    if "labels" in st:
        lab = st["labels"]
        lines += ["", "## Imitation labels", "",
                  f"- expert states (state, expert-action set) samples: {lab['expert_states']}",
                  f"- mean expert actions per state: {_fmt(lab['mean_expert_actions_per_state'], 2)}",
                  f"- failure states of infeasible assemblies: {lab['failure_states_of_infeasible']}"]
    lines += ["", "## Figures (cf. thesis Fig. 5.2)", ""]
    lines += [f"![{f}]({f})" for f in files]
    lines += ["", f"Produced by `asp-gym dataset-stats {ds.path}`.", ""]
    return "\n".join(lines)


def check_card_dir(dataset_dir: str | os.PathLike | None, out_dir: str | os.PathLike | None) -> Path:
    """The card directory for the dataset at ``dataset_dir``, checked before any work
    (:func:`asp_gym.files.check_output_dir`): ``out_dir``, by default ``<dataset_dir>/card``. The card's
    own folder ``<dataset_dir>/card`` is the one place inside the dataset it may go (the loader ignores it);
    anywhere else inside the dataset is refused.

    :param dataset_dir: the dataset directory (None: an in-memory dataset; then ``out_dir`` is required).
    :param out_dir: the card directory (None: ``<dataset_dir>/card``).
    :raises OutputPathError: for a directory that cannot be written, or inside the dataset.
    :raises ValueError: when both are None.
    """
    from asp_gym.files import check_output_dir

    if out_dir is None:
        if dataset_dir is None:
            raise ValueError("out_dir is required for a dataset without a path")
        out_dir = Path(dataset_dir) / "card"
    out = Path(out_dir).expanduser()
    own = dataset_dir is not None and out.resolve(strict=False) == (Path(dataset_dir) / "card").resolve(strict=False)
    return check_output_dir(out, "card directory", inputs=() if own else [dataset_dir])


def write_card(dataset: Dataset | str | os.PathLike, out_dir: str | os.PathLike | None = None) -> Path:
    """Write ``card.md``, ``stats.json`` and the Fig. 5.2 PNGs for a dataset; returns the card's path.

    :param dataset: a loaded :class:`~experts.dataset.Dataset` or a dataset directory.
    :param out_dir: output directory (default ``<dataset>/card``; checked first, see :func:`check_card_dir`).
    """
    if not isinstance(dataset, Dataset):
        check_card_dir(dataset, out_dir)  # before the dataset is loaded
    ds = dataset if isinstance(dataset, Dataset) else load_dataset(dataset)
    out = check_card_dir(ds.path, out_dir)
    out.mkdir(parents=True, exist_ok=True)
    st = compute_stats(ds)
    files = _plot_panels(st, out)
    public = {k: v for k, v in st.items() if not k.startswith("_")}
    (out / "stats.json").write_text(json.dumps(public, indent=2) + "\n", encoding="utf-8")
    card = out / "card.md"
    card.write_text(_markdown(st, ds, files), encoding="utf-8")
    return card
