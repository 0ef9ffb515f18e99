"""The analytic stability rule (``asp_gym.stability``) against the MuJoCo settle test
(``asp_gym.sim.settle``) on sampled states of generated 3D frames (issue 20: at least 99% of at least
1,000 states).

States: frames from :class:`asp_gym.generator3d.FrameGenerator` (one seeded Generator); per frame one
random placement walk under the validity rule (a uniform valid action of the frame's
:class:`asp_gym.core3d.FramesValidityTable` at each step, until none is left; ``--no-robot-rule`` walks
under its set-dependent part only: grounded or touching a placed part, at most ``--hold-budget`` held
clusters, none once finished), and up to ``--states-per-assembly`` distinct non-empty states of that walk,
until ``--num-states`` states. For every state S with held parts H (the analytic held clusters):

* *stable stay*: the settle test of S with H fixed moves no part outside H;
* *held fall*: for each held cluster C, the settle test of S with H minus C fixed (C released alone, the
  others as analysed) moves some part of C.

A state agrees when all its checks pass. The rule passes loads down (a stable cluster's weight, with what
it carries, goes to what it rests on: :mod:`asp_gym.stability`); the same rule judging every cluster by its
own weight (``pass_loads=False``) is scored by the same checks (its held set fixed; each of its held
clusters released alone) to show what the loads explain. Each disagreement is given a cause. For a stable
cluster that moved: "loaded from above" (the rule's held set holds it), "its support is loaded from above",
"its support moved" (a supporter moved for another reason), "hit by a falling part" (another cluster of the
state fell), "near its support edge" (its own centre of mass is less than 3 mm inside the hull) or "other".
For a held cluster that stayed: "centre of mass on its support edge" (inside the hull by less than the
rule's 0.5 mm: an unstable balance that the settle test cannot decide, so the result also gives the
agreement without the states that hold such a cluster), "loaded from above (a counterweight)", "leans on
a placed part beside it" (a side contact props it), "no support below" (it rests on nothing), "near its
support edge" (less than 3 mm outside: slower than the settle time) or "other".
Writes ``benchmarks/results/stability_settle.{json,md}`` (``--quick``: ``stability_settle_quick.*``;
``--results-dir`` redirects them)::

    MUJOCO_GL=egl .venv/bin/python -m benchmarks.stability_settle
    MUJOCO_GL=egl .venv/bin/python -m benchmarks.stability_settle --quick    # smoke test
"""

from __future__ import annotations

import statistics
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/stability_settle.py: run it from the repository root as "
                     "`python -m benchmarks.stability_settle`") from None

EDGE_MM = 3.0
"""A centre of mass closer than this to its support hull's edge counts as "near its support edge" [mm]."""
MAX_EXAMPLES = 10
"""Disagreeing states recorded in full in the result file."""
CASCADES = ("its support moved", "its support is loaded from above", "hit by a falling part")
"""Causes that follow from another one in the same state."""


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``).

    :param num_states: sampled states.
    :param min_parts: smallest frame.
    :param max_parts: largest frame.
    :param hold_budget: held clusters allowed at a time along the walks.
    :param robot_rule: walk under the whole validity rule (``FramesChecker(robot).table``: reach, blockers,
        holders and stability); ``--no-robot-rule``: under its set-dependent part only (no MuJoCo table).
    :param robot: robot name for the validity tables.
    :param states_per_assembly: distinct states taken from one frame's walk, at most.
    :param steps: settle-test steps.
    :param friction: friction coefficient of the settle test (default: aluminium on aluminium).
    :param seed: seed of the frames and the walks.
    :param results_dir: where the result files go (default benchmarks/results).
    :param name: suffix of the result files (e.g. a friction sensitivity run).
    :param quick: tiny budget (smoke test).
    """

    num_states: int = 1000
    min_parts: int = 3
    max_parts: int = 15
    hold_budget: int = 1
    robot_rule: bool = True
    robot: str = "iiwa7"
    states_per_assembly: int = 4
    steps: int = 300
    friction: float = 1.05
    seed: int = 0
    results_dir: str = ""
    name: str = ""
    quick: bool = False

    def __post_init__(self) -> None:
        if self.quick:
            self.num_states = 12


def _stability_moves(assembly, facts, budget: int):
    """``state -> bitmask of placeable parts`` under the rule's set-dependent part only (no robot)."""
    n = assembly.num_parts
    full = (1 << n) - 1
    touching = np.asarray(assembly.touching, dtype=bool)
    nbr = [sum(1 << j for j in range(n) if touching[a, j]) for a in range(n)]
    grounded = [bool(assembly.on_table[a]) and not bool(facts.is_bracket[a]) for a in range(n)]

    def moves(state: int) -> int:
        return sum(1 << a for a in range(n) if not state >> a & 1 and (grounded[a] or nbr[a] & state)
                   and facts.num_held(state | 1 << a) <= budget
                   and (state | 1 << a != full or facts.num_held(state | 1 << a) == 0))

    return moves


def _walk(moves, rng: np.random.Generator) -> list[int]:
    """The states (bitmasks) of one random placement walk: a uniform valid action at each step."""
    state, out = 0, []
    while mask := moves(state):
        options = [a for a in range(mask.bit_length()) if mask >> a & 1]
        state |= 1 << options[int(rng.integers(len(options)))]
        out.append(state)
    return out


def _supporters(facts, cluster: int, state: int) -> int:
    """Placed parts outside ``cluster`` that some member of it rests on."""
    n = facts.num_parts
    patches = np.asarray(facts.patches)
    members = [i for i in range(n) if cluster >> i & 1]
    return sum(1 << j for j in range(n) if state >> j & 1 and not cluster >> j & 1
               and any(not np.isnan(patches[i, j, :, 0]).all() for i in members))


def _below(facts, cluster: int, state: int) -> int:
    """Placed parts that ``cluster`` rests on, directly or through other placed parts."""
    seen, frontier = 0, _supporters(facts, cluster, state)
    while frontier & ~seen:
        seen |= frontier
        frontier = _supporters(facts, seen, state) & ~cluster
    return seen


def _stable_cause(facts, edge_in, loaded: int, cluster: int, state: int, moved: int) -> str:
    if cluster & loaded:
        return "loaded from above"
    if _below(facts, cluster, state) & loaded:
        return "its support is loaded from above"
    if _supporters(facts, cluster, state) & moved:
        return "its support moved"
    if not edge_in.is_stable(cluster, state):
        return "near its support edge"
    return "other"


def _rests(patches: np.ndarray, i: int, j: int) -> bool:
    """Part ``i`` rests on part ``j`` (``j = N``: the table)."""
    return not np.isnan(patches[i, j, :, 0]).all()


def _held_cause(assembly, facts, probes, loaded: int, cluster: int, state: int) -> str:
    if probes["at_edge"].is_stable(cluster, state):
        return "centre of mass on its support edge (within the rule's 0.5 mm margin)"
    if not cluster & loaded:
        return "loaded from above (a counterweight)"
    patches = np.asarray(facts.patches)
    n = facts.num_parts
    touching = np.asarray(assembly.touching, dtype=bool)
    inside = [i for i in range(n) if cluster >> i & 1]
    others = [j for j in range(n) if state >> j & 1 and not cluster >> j & 1]
    if any(touching[i, j] and not _rests(patches, i, j) and not _rests(patches, j, i)
           for i in inside for j in others):
        return "leans on a placed part beside it (side contact)"
    if not any(_rests(patches, i, j) for i in inside for j in others + [n]):
        return "no support below"
    if probes["edge_out"].is_stable(cluster, state):
        return "near its support edge"
    return "other"


def _settle_checks(assembly, facts, state: int, held: int, args: Args, cfg, costs: list[float]):
    """The settle test of ``state`` with ``held`` fixed, and one per held cluster released alone."""
    from asp_gym.sim.settle import settle_test

    t0 = time.perf_counter()
    res = settle_test(assembly, state, held, steps=args.steps, config=cfg)
    costs.append(time.perf_counter() - t0)
    released = {}
    for c in (c for c in facts.clusters(state) if c & held):
        t0 = time.perf_counter()
        released[c] = settle_test(assembly, state, held & ~c, steps=args.steps, config=cfg).moved
        costs.append(time.perf_counter() - t0)
    return res, released


def _check_state(assembly, facts, probes, state: int, args: Args, cfg, costs: list[float]) -> dict:
    """The settle checks of one state under the rule and under the same rule without loads."""
    hold = facts.hold_state(state)
    loaded = hold.held_parts
    own = probes["own_weight"].held_parts(state)
    res, released = _settle_checks(assembly, facts, state, hold.held_parts, args, cfg, costs)
    causes: list[str] = []
    stray = res.moved & ~hold.held_parts
    for c in facts.clusters(state):
        if c & stray:
            causes.append("stable moved: " + _stable_cause(facts, probes["edge_in"], loaded, c, state, res.moved))
    if any(c.endswith("from above") for c in causes):  # the rest of a collapse: hit by what fell
        causes = [c.replace(": other", ": hit by a falling part") for c in causes]
    for c, moved in released.items():
        if not moved & c:
            causes.append("held stayed: " + _held_cause(assembly, facts, probes, loaded, c, state))
    if own == hold.held_parts:
        own_ok = not causes
    else:
        res_o, released_o = _settle_checks(assembly, facts, state, own, args, cfg, costs)
        own_ok = not res_o.moved & ~own and all(m & c for c, m in released_o.items())
    placed_free = [(state & ~hold.held_parts) >> i & 1 for i in range(assembly.num_parts)]
    return {"state": state, "held": hold.held_parts, "num_held": hold.num_held, "stable_ok": not stray,
            "on_edge": any(probes["at_edge"].is_stable(c, state) for c in hold.held_clusters),
            "held_fell": [bool(m & c) for c, m in released.items()], "causes": causes,
            "own_weight_held": own, "own_weight_agrees": bool(own_ok),
            "max_stable_disp_mm": float(np.nanmax(np.where(placed_free, res.displacement_mm, np.nan),
                                                  initial=0.0))}


def _sample(args: Args):
    """(assembly, kind, state) triples: one walk per frame, distinct states, until ``num_states``."""
    from asp_gym.generator3d import FrameGenerator
    from asp_gym.sim.checker3d import FramesChecker
    from asp_gym.stability import stability_facts

    rng = np.random.default_rng(args.seed)
    gen = FrameGenerator(min_parts=args.min_parts, max_parts=args.max_parts)
    checker = FramesChecker(args.robot) if args.robot_rule else None
    out = []
    while len(out) < args.num_states:
        assembly, kind = gen.sample_with_kind(rng)
        if checker is not None:
            table = checker.table(assembly, hold_budget=args.hold_budget)
            facts, moves = table.stability, table.valid_actions
        else:
            facts = stability_facts(assembly)
            moves = _stability_moves(assembly, facts, args.hold_budget)
        states = _walk(moves, rng)
        if not states:
            continue
        take = rng.choice(len(states), size=min(args.states_per_assembly, len(states)), replace=False)
        out.extend((assembly, kind, facts, states[int(k)]) for k in sorted(take))
    return out[:args.num_states]


def run(args: Args) -> dict:
    from asp_gym.sim.settle import SettleConfig
    from asp_gym.stability import stability_facts

    cfg = SettleConfig(friction=args.friction)
    t_start = time.perf_counter()
    samples = _sample(args)
    rows, costs, examples = [], [], []
    probe_cache: dict[int, dict] = {}
    for assembly, kind, facts, state in samples:
        key = id(assembly)
        if key not in probe_cache:
            probe_cache.clear()
            number = len({r["assembly"] for r in rows})
            probe_cache[key] = {name: stability_facts(assembly, eps_mm=eps) for name, eps in
                                (("edge_in", EDGE_MM), ("at_edge", 0.0), ("edge_out", -EDGE_MM))}
            probe_cache[key]["own_weight"] = stability_facts(assembly, pass_loads=False)
        row = _check_state(assembly, facts, probe_cache[key], state, args, cfg, costs)
        row.update(assembly=number, num_parts=assembly.num_parts, kind=kind, placed=bin(state).count("1"))
        rows.append(row)
        if row["causes"] and len(examples) < MAX_EXAMPLES:
            examples.append({"assembly": assembly.to_dict(), "state": state, "held": row["held"],
                             "causes": row["causes"]})
    return _summary(args, rows, costs, examples, time.perf_counter() - t_start)


def _share(rows: list[dict]) -> float | None:
    return sum(not r["causes"] for r in rows) / len(rows) if rows else None


def _root_causes(row: dict) -> set[str]:
    """A disagreeing state's causes, without the cascades (:data:`CASCADES`) when it has another one."""
    causes = set(row["causes"])
    rest = {c for c in causes if not c.endswith(CASCADES)}
    return rest or causes


def _grouped(rows: list[dict], key: str) -> dict[str, dict]:
    out = {}
    for value in sorted({r[key] for r in rows}):
        group = [r for r in rows if r[key] == value]
        out[str(value)] = {"states": len(group), "agreement": _share(group)}
    return out


def _summary(args: Args, rows: list[dict], costs: list[float], examples: list[dict], wall_s: float) -> dict:
    from benchmarks.code_version import code_version

    held_checks = [f for r in rows for f in r["held_fell"]]
    return {
        "states": len(rows),
        "assemblies": len({r["assembly"] for r in rows}),
        "states_with_held": sum(r["num_held"] > 0 for r in rows),
        "agreement": _share(rows),
        "states_on_edge": sum(r["on_edge"] for r in rows),
        "agreement_off_edge": _share([r for r in rows if not r["on_edge"]]),
        "agreement_own_weight": sum(r["own_weight_agrees"] for r in rows) / len(rows) if rows else None,
        "states_own_weight_differs": sum(r["own_weight_held"] != r["held"] for r in rows),
        "states_rule_unsafe": sum(any(c.startswith("stable moved") for c in r["causes"]) for r in rows),
        "states_rule_conservative": sum(bool(r["causes"]) and all(c.startswith("held stayed") for c in r["causes"])
                                        for r in rows),
        "stable_checks": len(rows),
        "stable_stayed": sum(r["stable_ok"] for r in rows),
        "held_checks": len(held_checks),
        "held_fell": sum(held_checks),
        "disagreeing_checks_by_cause": dict(Counter(c for r in rows for c in r["causes"]).most_common()),
        "disagreeing_states_by_root_cause": dict(Counter(c for r in rows for c in _root_causes(r)).most_common()),
        "by_size": _grouped(rows, "num_parts"),
        "by_kind": _grouped(rows, "kind"),
        "max_stable_displacement_mm": max((r["max_stable_disp_mm"] for r in rows if r["stable_ok"]), default=0.0),
        "settle_tests": len(costs),
        "settle_ms": {"mean": 1e3 * statistics.fmean(costs), "median": 1e3 * statistics.median(costs),
                      "max": 1e3 * max(costs)} if costs else None,
        "wall_s": wall_s,
        "code_version": code_version(),
        "examples": examples,
    }


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def report(args: Args, res: dict) -> tuple[str, None]:
    walk = f"the whole validity rule, robot {args.robot}" if args.robot_rule else "the rule's set-dependent part"
    lines = [f"## Analytic stability vs the MuJoCo settle test ({res['states']} states)", "",
             f"{res['states']} states of {res['assemblies']} generated frames ({args.min_parts}-{args.max_parts} "
             f"parts; walks under {walk}, hold budget {args.hold_budget}), {res['states_with_held']} of them with "
             "a held cluster. "
             f"Agreement: **{_pct(res['agreement'])}** of the states; {_pct(res['agreement_off_edge'])} of the "
             f"{res['states'] - res['states_on_edge']} that hold no cluster whose centre of mass lies on its "
             "support edge (within the rule's 0.5 mm margin: an unstable balance the settle test cannot decide). "
             f"The rule passes loads down to the supports; judging each cluster by its own weight instead "
             f"(`pass_loads=False`; its held set differs in {res['states_own_weight_differs']} states) the "
             f"agreement is {_pct(res['agreement_own_weight'])}. The rule is unsafe (a part it calls stable falls) in "
             f"{res['states_rule_unsafe']} states and only "
             f"conservative (a cluster it holds would stand) in {res['states_rule_conservative']}. "
             f"Stable parts stood in {res['stable_stayed']} of {res['stable_checks']} states; held clusters "
             f"released alone fell in {res['held_fell']} of {res['held_checks']}. Largest displacement of a "
             f"stable part in an agreeing state: {res['max_stable_displacement_mm']:.2f} mm (threshold 2 mm).", ""]
    if res["settle_ms"]:
        ms = res["settle_ms"]
        lines += [f"Cost: {res['settle_tests']} settle tests of {args.steps} steps: {ms['mean']:.1f} ms mean, "
                  f"{ms['median']:.1f} ms median, {ms['max']:.1f} ms max per test (one process on the shared "
                  f"2-core machine; {res['wall_s']:.0f} s in all).", ""]
    states = res["disagreeing_states_by_root_cause"]
    checks = res["disagreeing_checks_by_cause"]
    rows = [(c, states.get(c, 0), k) for c, k in checks.items()] or [("none", 0, 0)]
    lines += ["### Disagreements by cause", "",
              "A state may have several; *states* counts a state once per cause and leaves out the cascades "
              "(its support moved or is loaded from above, hit by a falling part) where it has another cause.", "",
              C.md_table(["cause", "states", "checks"], rows), "", "### By size", "",
              C.md_table(["parts", "states", "agreement"],
                         [(n, v["states"], _pct(v["agreement"])) for n, v in res["by_size"].items()]),
              "", "### By kind", "",
              C.md_table(["kind", "states", "agreement"],
                         [(k, v["states"], _pct(v["agreement"])) for k, v in res["by_kind"].items()])]
    return "\n".join(lines), None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.stability_settle", Args, argv, __doc__.split("\n\n")[0], run, report)


if __name__ == "__main__":
    main()
