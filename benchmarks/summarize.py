"""Write the results sections of README.md and benchmarks/README.md from the committed result files.

Every figure in the two READMEs comes from a file in ``benchmarks/results/`` that a benchmark script
wrote; this script copies them in, between ``<!-- results:begin ... -->`` / ``<!-- results:end -->``
markers, so no figure is typed by hand. ``--check`` exits with status 1 when a README is out of date
(a test runs it)::

    .venv/bin/python -m benchmarks.summarize            # rewrite the sections
    .venv/bin/python -m benchmarks.summarize --check    # fail if they differ from the result files
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable
from pathlib import Path

from asp_gym.files import atomic_write

try:
    from benchmarks._glance import RESULTS, load
    from benchmarks._glance_flat import glance_bc_vs_rl, glance_feasibility, glance_planning, glance_speed
    from benchmarks._glance_frames3d import glance_frames3d
    from benchmarks._glance_frames3d_learning import glance_frames3d_learning
    from benchmarks._glance_leaderboard import glance_leaderboard
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/summarize.py: run it from the repository root as "
                     "`python -m benchmarks.summarize`") from None

ROOT = Path(__file__).resolve().parents[1]
BEGIN = "<!-- results:begin (written by benchmarks/summarize.py from benchmarks/results/*.json; do not edit) -->"
END = "<!-- results:end -->"

SECTIONS = [
    ("leaderboard", "Leaderboard on flat-v0: every agent through agents.benchmark, 3 training seeds"),
    ("default_planner", "What `agents.train_bc` gives with its defaults"),
    ("sequence_prediction", "Sequence prediction on the 20k dataset: relational network and learned validity model"),
    ("sequence_prediction_thesis", "Sequence prediction on the 20k dataset: the thesis network"),
    ("ablations", "Ablations: what makes the thesis network learn; positional encodings"),
    ("planning_time", "Planning time per assembly size"),
    ("feasibility", "Feasibility prediction: scorers, transfer across sizes, the FeasibilityFilter"),
    ("feasibility_binary", "Feasibility prediction: the binary set-size baseline under other training choices"),
    ("explain_agreement", "Explanations of infeasibility against the exact expert"),
    ("knowledge_transfer", "Knowledge transfer across assembly sizes"),
    ("env_throughput", "Environment throughput and constraint statistics"),
    ("expert_throughput", "Expert labelling throughput"),
    ("generation_backends", "Dataset generation on Ray and on local processes"),
    ("bc_vs_rl", "Imitation versus RL on one env: BC and the RL baselines on held-out assemblies"),
    ("bc_vs_rl_long", "Imitation versus RL: a longer MaskablePPO + graph extractor run"),
    ("bc_vs_rl_long_s13", "Imitation versus RL: the same 500k-step run with today's RLConfig defaults"),
    ("rl_schedule_curves_epochs", "RL update schedule: 2 against 3 MaskablePPO epochs per rollout, 500k env steps"),
    ("episode_throughput", "Episode throughput with stored validity tables"),
    ("stability_settle", "3D level: analytic stability against the MuJoCo settle test"),
    ("pairwise_gap", "3D level: the pairwise gap per level and size"),
    ("frames3d_difficulty", "3D level: difficulty per size"),
    ("frames3d_expert", "3D level: the exact expert against brute force, every sequence replayed"),
    ("frames3d_speed", "3D level: speed of tables, labelling and steps"),
    ("frames3d_speed_baseline", "3D level: the same speed benchmark on the code before this session's checker changes"),
    ("sequence_prediction_frames3d", "3D level: sequence prediction (4-fold CV) and transfer to 8-12 parts"),
    ("sequence_prediction_frames3d_learned", "3D level: the validity model with a learned stability rule"),
    ("transfer_frames3d", "3D level: transfer of the validity models fitted on the whole train split"),
    ("transfer_frames3d_learned", "3D level: the same transfer with the stability rule learned too"),
    ("bc_vs_rl_frames3d", "3D level: BC against MaskablePPO + graph extractor"),
    ("bc_vs_rl_frames3d_long", "3D level: a longer MaskablePPO + graph extractor run"),
    ("feasibility_frames3d", "3D level: feasibility from feasible frames only, per infeasibility kind, and the filter"),
    ("feasibility_frames3d_kinds", "3D level: feasibility for the rare infeasibility kinds, drawn apart"),
    ("training_speed", "Training speed: RL env steps/s and train_bc, before and after"),
    ("demo_time", "The main job's wall time: asp-gym demo, idle and next to a busy process"),
    ("plan_threads", "Planning speed with one or two torch threads, idle and next to a busy process"),
    ("profile_model", "Training speed: the network's forward and backward, old and new code in one process"),
]
"""(result name, heading) of the per-script sections of benchmarks/README.md, in order."""


def readme_section() -> str:
    """The README's results section."""
    out: list[str] = []
    for part in (glance_leaderboard, glance_planning, glance_feasibility, glance_bc_vs_rl, glance_frames3d,
                 glance_frames3d_learning, glance_speed):
        part(out)
    out.append("Each script's full table, command and plots: [benchmarks/README.md](benchmarks/README.md).")
    return "\n".join(out)


# ------------------------------------------------------------------------------------------ benchmarks/README
def benchmarks_section() -> str:
    out = []
    for name, heading in SECTIONS:
        md_path = RESULTS / f"{name}.md"
        res = load(name)
        if res is None or not md_path.exists():
            continue
        body = md_path.read_text()
        body = re.sub(r"^<!--.*?-->\s*", "", body, flags=re.S)  # the do-not-edit header
        body = re.sub(r"^Command: `.*?`\s*", "", body)
        body = re.sub(r"^## [^\n]*\n", "", body.lstrip(), count=1)  # the section heading replaces the file's own
        body = re.sub(r"^(#+) ", lambda m: "#" * (len(m.group(1)) + 1) + " ", body, flags=re.M)  # nest headings
        out += [f"### {heading}", "", f"Script `benchmarks/{_script(res, name)}`; "
                f"result files `benchmarks/results/{name}.json` / `.md`.", "", "```bash",
                res.get("command") or "", "```", "", body.strip(), ""]
        for png in sorted(RESULTS.glob(f"{name}_*.png")):
            if _figure_owner(png.name) == name:
                out += [f"![{png.stem}](results/{png.name})", ""]
    return "\n".join(out)


def _script(res: dict, name: str) -> str:
    """The file of the script that wrote result ``name``: the module its command runs
    (``.venv/bin/python -m benchmarks.feasibility_binary ...`` -> ``feasibility_binary.py``)."""
    words = (res.get("command") or "").split()
    if len(words) > 2 and words[1] == "-m" and words[2].startswith("benchmarks."):
        return words[2].split(".", 1)[1].replace(".", "/") + ".py"
    raise SystemExit(f"benchmarks/results/{name}.json: its command {res.get('command')!r} names no benchmarks "
                     "module; rerun the script that wrote it")


def _figure_owner(png: str) -> str:
    """The longest result name that the figure's name starts with (``sequence_prediction_thesis_x.png``
    belongs to ``sequence_prediction_thesis``, not to ``sequence_prediction``)."""
    names = [p.stem for p in RESULTS.glob("*.json")]
    return max((n for n in names if png.startswith(n + "_")), key=len, default="")


# ------------------------------------------------------------------------------------------ main
def _replace(text: str, section: str, where: Path) -> str:
    start = text.find(BEGIN)
    stop = text.find(END)
    if start < 0 or stop < start:
        raise SystemExit(f"{where}: no '{BEGIN}' ... '{END}' markers")
    return text[: start + len(BEGIN)] + "\n" + section.strip() + "\n" + text[stop:]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--check", action="store_true", help="exit 1 if a README differs from the result files")
    args = p.parse_args(argv)
    jobs: list[tuple[Path, Callable[[], str]]] = [(ROOT / "README.md", readme_section),
                                                  (ROOT / "benchmarks" / "README.md", benchmarks_section)]
    stale = []
    for path, make in jobs:
        text = path.read_text()
        new = _replace(text, make(), path)
        if new != text:
            stale.append(path)
            if not args.check:
                atomic_write(path, new.encode("utf-8"))
    if args.check and stale:
        print("out of date (run .venv/bin/python -m benchmarks.summarize): " + ", ".join(str(p) for p in stale))
        return 1
    print("up to date" if args.check else f"wrote {', '.join(str(p) for p in stale) or 'nothing (up to date)'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
