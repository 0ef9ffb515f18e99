"""The 3D level's part of the README's results (written by :mod:`benchmarks.summarize`)."""

from __future__ import annotations

from benchmarks._glance import fmt, load, src_link

__all__ = ["glance_frames3d"]


def glance_frames3d(out: list[str]) -> None:
    """The 3D level at a glance: why it exists (the pairwise gap), its physics check, difficulty and speed."""
    gap, settle, diff, speed = (load(n) for n in ("pairwise_gap", "stability_settle", "frames3d_difficulty",
                                                  "frames3d_speed"))
    items = []
    if gap:
        sizes = sorted(gap["frames3d"], key=int)
        flat_max = max(gap["flat"].values())
        items.append(f"pairwise gap (share of reachable state-action pairs that facts observed on states of at most "
                     f"two parts compose wrongly): flat {fmt(flat_max, 3, pct=True)} at every size (exact by "
                     f"construction); frames3d {fmt(gap['frames3d'].get('7'), 3, pct=True)} at 7 parts, "
                     f"{fmt(gap['frames3d'][sizes[0]], 3, pct=True)} at {sizes[0]} to "
                     f"{fmt(gap['frames3d'][sizes[-1]], 3, pct=True)} at {sizes[-1]} ({src_link('pairwise_gap')})")
    if settle:
        items.append(f"the analytic stability rule agrees with a MuJoCo settle test (free bodies under gravity, "
                     f"brackets welded) on {fmt(settle['agreement'], 3, pct=True)} of {settle['states']:,} sampled "
                     f"states ({fmt(settle['agreement_own_weight'], 3, pct=True)} without passing loads down; "
                     f"{src_link('stability_settle')})")
    if diff:
        for lo, hi in ((3, 7), (8, 12)):
            rows = [diff["frames3d"][str(n)] for n in range(lo, hi + 1) if str(n) in diff["frames3d"]]
            if not rows:
                continue
            total = sum(r["assemblies"] for r in rows)
            kinds: dict[str, float] = {}
            for r in rows:
                for k, v in r["infeasible_by_kind"].items():
                    kinds[k] = kinds.get(k, 0.0) + v * r["assemblies"]
            inf = sum(r["infeasible_share"] * r["assemblies"] for r in rows) / total
            by = ", ".join(f"{k} {fmt(v / total, 3, pct=True)}" for k, v in sorted(kinds.items(), key=lambda kv: -kv[1]))
            rs = [r["masked_random_success"] for r in rows if r["masked_random_success"] is not None]
            items.append(f"{lo}-{hi} parts: {fmt(inf, 3, pct=True)} of natural frames infeasible ({by}); masked-random "
                         f"success on feasible ones {fmt(sum(rs) / len(rs), 3, pct=True) if rs else '-'} "
                         f"({src_link('frames3d_difficulty')})")
    ex = load("frames3d_expert")
    if ex:
        items.append(f"the exact expert equals brute force over all N! orders on {ex['assemblies'] - ex['mismatches']} of "
                     f"{ex['assemblies']} natural 3-7-part frames, and {ex['sequences'] - ex['env_replay_failures']:,} of "
                     f"its {ex['sequences']:,} orders replay through the env ({src_link('frames3d_expert')})")
    if speed:
        t7, lab = speed["table"].get("7"), speed["labelling"]
        la = (speed.get("load_average_1_5_15_min") or {}).get("start")
        cpu = "cpu_mean_ms" in (t7 or {})
        where = f"one core, load average {la[0]:.0f} on 2 cores" if la else "one core"
        items.append(f"speed ({where}): a 7-part table "
                     + (f"{fmt(t7['cpu_mean_ms'], 1)} ms of CPU ({fmt(t7['mean_ms'], 1)} ms wall)" if cpu
                        else f"{fmt(t7['mean_ms'], 1) if t7 else '-'} ms")
                     + ", expert labelling on the 3-7 mix "
                     + (f"{lab['cpu_rate_per_s']:,.1f} assemblies per CPU-second" if "cpu_rate_per_s" in lab
                        else f"{lab['rate_per_s']:,.1f} assemblies/s")
                     + f", {speed['env_steps_per_s']['gym.make']:,.0f} env steps/s on stored tables "
                     f"({src_link('frames3d_speed')})")
    if items:
        out += ["**The 3D level** (`AssemblySeq3D-v0`: gravity, a hold budget of 1, full robot motion; natural "
                "frames of 3-15 parts):", ""] + [f"* {s}" for s in items] + [""]
