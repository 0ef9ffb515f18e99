"""What the PPO update schedule does to learning (issue 23): MaskablePPO + graph extractor learning curves for
several ``(n_steps, batch_size, n_epochs)`` schedules, same seeds, held-out success against env steps.

Each arm trains :func:`agents.train_rl` (``"maskable_ppo"``, the graph extractor, the other options at their
defaults) on the feasible assemblies of ``flat-v0``'s ``train`` split and evaluates greedily every ``--eval-every``
env steps on ``--eval-episodes`` feasible assemblies of the ``val`` split (the same ones for every arm: the
first of the split). Selection only ever looks at ``val``; no test split is read. Per arm and seed the job
result is kept under ``--out`` (a rerun with the same settings reuses it). Writes
``benchmarks/results/rl_schedule_curves.{json,md}`` (``--name``: ``rl_schedule_curves_<name>.*``).

Run (one process, one torch thread; the arms run one after another)::

    .venv/bin/python -m benchmarks.rl_schedule_curves --arms 64x512x5 64x1024x2 --steps 100000
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/rl_schedule_curves.py: run it from the repository root as "
                     "`python -m benchmarks.rl_schedule_curves`") from None


@dataclass
class Args:
    """Budget of the benchmark."""

    arms: tuple[str, ...] = field(default=("64x512x5", "64x1024x2"), metadata={
        "help": "schedules n_steps x batch_size x n_epochs [x n_envs] [@network] (64x512x5: the defaults before "
                "issue 23's change; n_envs 16 when not given; @small: RLConfig.network)"})
    steps: int = field(default=100_000, metadata={"help": "env steps per arm"})
    eval_every: int = field(default=10_000, metadata={"help": "env steps between held-out evaluations"})
    eval_episodes: int = field(default=200, metadata={"help": "held-out val assemblies per evaluation"})
    seeds: tuple[int, ...] = field(default=(0,), metadata={"help": "seeds of the models and the envs"})
    suite: str = field(default="flat-v0", metadata={"help": "benchmark suite (train and val splits)"})
    out: str = field(default="runs/rl_schedule_curves", metadata={"help": "per-job results"})
    quick: bool = field(default=False, metadata={"help": "tiny budgets (smoke test)"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = field(default="", metadata={"help": "result files rl_schedule_curves_<name>.*"})
    note: str = field(default="", metadata={"help": "a line for the report (e.g. which code ran which job)"})

    def __post_init__(self) -> None:
        for arm in self.arms:
            parse_arm(arm)
        if self.quick:
            self.steps, self.eval_every, self.eval_episodes = 512, 256, 8


def parse_arm(arm: str) -> dict:
    """``"64x512x5"`` -> ``{"n_steps": 64, "batch_size": 512, "n_epochs": 5, "n_envs": 16}`` (a fourth number:
    ``n_envs``; a suffix ``@NAME``: ``RLConfig.network``, e.g. ``32x512x3x32@small``)."""
    from agents.rl.config import RL_NETWORKS

    schedule, _, network = arm.partition("@")
    if network and network not in RL_NETWORKS:
        raise SystemExit(f"--arms: {arm!r}: network {network!r} is not one of {RL_NETWORKS}")
    try:
        values = [int(v) for v in schedule.split("x")]
        if len(values) not in (3, 4):
            raise ValueError(arm)
    except ValueError:
        raise SystemExit(f"--arms: {arm!r} is not n_steps x batch_size x n_epochs [x n_envs] [@network] (e.g. "
                         "64x512x5)") from None
    out = dict(zip(("n_steps", "batch_size", "n_epochs", "n_envs"), values + [16] * (4 - len(values)), strict=True))
    return out | ({"network": network} if network else {})


def run_job(arm: str, seed: int, train, val, args: Args) -> dict:
    from agents.rl import RLConfig, train_rl

    job = Path(args.out) / f"{arm}_s{seed}_{args.steps}_{args.eval_every}_{args.eval_episodes}.json"
    stored = C.read_json(job)
    if stored is not None:
        return stored
    cfg = RLConfig(total_timesteps=args.steps, seed=seed, eval_every=args.eval_every,
                   eval_episodes=args.eval_episodes, progress=False, num_threads=1, **parse_arm(arm))
    c0 = time.process_time()
    pol = train_rl("maskable_ppo", train, eval_assemblies=val, config=cfg)
    info = pol.train_info
    res = {"arm": arm, "seed": seed, "config": pol.config.to_dict(), "cpu_seconds": time.process_time() - c0,
           "timesteps": info["timesteps"], "train_seconds": info["train_seconds"], "steps_per_s": info["steps_per_s"],
           "curve": [{k: p[k] for k in ("timesteps", "success_rate", "dead_end_rate", "train_seconds")}
                     for p in info["curve"]]}
    C.write_json_atomic(job, res)
    return res


def run(args: Args) -> dict:
    import experts

    train = experts.load_suite(args.suite, "train", progress=False).feasible_only()
    val = list(experts.load_suite(args.suite, "val", progress=False).feasible_only())[: args.eval_episodes]
    jobs = [run_job(arm, seed, train, val, args) for arm in args.arms for seed in args.seeds]
    return {"suite": args.suite, "train_assemblies": len(train), "val_assemblies": len(val), "jobs": jobs,
            "args": asdict(args)}


def report(args: Args, res: dict) -> tuple[str, None]:
    from agents.intervals import wilson_interval

    every = args.eval_every

    def point(t: int) -> int:  # the evaluation a point belongs to (32 envs step 32 at a time: 10,016 is 10k)
        return round(t / every) * every

    steps = sorted({point(p["timesteps"]) for j in res["jobs"] for p in j["curve"]})
    head = ["arm (n_steps x batch x epochs [x envs])", "seed", *[f"{s / 1000:g}k" for s in steps],
            "CPU s (evaluations included)"]
    rows = []
    for j in res["jobs"]:
        by_step = {point(p["timesteps"]): p["success_rate"] for p in j["curve"]}  # (the final point last)
        rows.append([j["arm"], j["seed"], *[C.fmt(by_step.get(s)) for s in steps],
                     f"{j['cpu_seconds']:.0f}"])
    n = res["val_assemblies"]
    lo, hi = wilson_interval(round(0.9 * n), n)
    lines = [f"# MaskablePPO + graph: held-out success per PPO update schedule ({res['suite']})", "",
             f"Train: {res['train_assemblies']} feasible assemblies of the train split; each point: greedy success "
             f"on the first {n} feasible assemblies of the val split (95% interval at 0.90: {lo:.3f}-{hi:.3f}). "
             f"One torch thread; the CPU seconds are the whole job's.", "",
             C.md_table(head, rows), ""] + ([args.note, ""] if args.note else [])
    return "\n".join(lines), None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.rl_schedule_curves", Args, argv, __doc__.split("\n")[0], run, report)


if __name__ == "__main__":
    main()
