"""The leaderboard on a benchmark suite (issue 22): every agent scored by :func:`agents.benchmark` on the
suite's test split(s), trained agents over several training seeds, selection on ``val`` only.

Rows (:data:`benchmarks._leaderboard_agents.AGENTS`): the exhaustive expert (the upper bound; PRIVILEGED),
masked-random (the env's mask; PRIVILEGED), BC with the thesis network, the relational network and the
relational network + learned validity model (the default ``train_bc``'s models, trained with the thesis's
constant-rate budget and the long validity fit, the defaults until session 12), MaskablePPO, PPO and DQN with the
graph extractor, and the masked-random + oracle search control. For each: greedy success, model-only search
(the agent's own probabilities and validity, no env table) and oracle search (the env's validity table:
PRIVILEGED), dead-end and invalid-action rates, states evaluated per success and plan time; a Wilson 95%
interval over assemblies, and for the trained rows the mean and a t interval over the training seeds (each
seed's Wilson interval kept).

Selection: BC stops early on the loss of the first ``--bc-val`` records of ``val``; RL keeps the checkpoint
with the best greedy success on the first ``--rl-val`` records of ``val`` (evaluated every
``--rl-eval-every`` env steps). ``test`` is scored once per row (the first ``--max-assemblies`` records).

Writes ``benchmarks/results/leaderboard.{json,md}``; every job (one agent and training seed) is stored in
``--out``/jobs with its settings and the library's code version, so an interrupted run resumes. On the
shared 2-core machine, two processes then the report::

    nice -n 10 .venv/bin/python -m benchmarks.leaderboard --only-kind bc,expert,masked-random &
    nice -n 10 .venv/bin/python -m benchmarks.leaderboard --only-kind rl
    .venv/bin/python -m benchmarks.leaderboard --report-only
"""

from __future__ import annotations

import functools
import os
import sys
import time
from dataclasses import dataclass, field

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/leaderboard.py: run it from the repository root as "
                     "`python -m benchmarks.leaderboard`") from None
from benchmarks._leaderboard_agents import AGENTS, ExpertPlan, trainer
from benchmarks._leaderboard_report import leaderboard_rows, markdown

CACHE_VERSION = 1
"""Bump when a job's result changes for a reason the library's code version does not see."""
KINDS = ("expert", "masked-random", "bc", "rl")


@dataclass
class Args:
    suite: str = field(default="flat-v0", metadata={"help": "suite name or spec file (experts.load_suite)"})
    dataset: str = field(default="", metadata={"help": "instead of the suite: a dataset directory split 60/20/20 "
                                                      "into train/val/test (smoke tests)"})
    splits: tuple[str, ...] = field(default=("test",), metadata={"help": "the splits scored"})
    seeds: tuple[int, ...] = field(default=(0, 1, 2), metadata={"help": "training seeds of the trained rows"})
    max_assemblies: int = field(default=300, metadata={"help": "records scored per split (the first ones)"})
    time_budget_ms: float = field(default=250.0, metadata={"help": "search time budget per episode [ms] of "
                                                                   "both search modes and the control"})
    episode_seed: int = field(default=0, metadata={"help": "episode i resets with episode_seed + i"})
    bc_train: int = field(default=1000, metadata={"help": "BC: the first N records of train (labelled)"})
    bc_val: int = field(default=200, metadata={"help": "BC: the first N records of val (early stopping)"})
    bc_epochs: int = field(default=8, metadata={"help": "BC: maximum epochs"})
    bc_patience: int = field(default=2, metadata={"help": "BC: epochs without a better val loss before stopping"})
    rl_steps: int = field(default=30_000, metadata={"help": "RL: env steps per training seed"})
    rl_pool: int = field(default=1000, metadata={"help": "RL: the first N feasible train records (episodes)"})
    rl_val: int = field(default=100, metadata={"help": "RL: the first N val records (checkpoint selection)"})
    rl_eval_every: int = field(default=10_000, metadata={"help": "RL: env steps between val evaluations"})
    rl_envs: int = field(default=16, metadata={"help": "RL: parallel envs"})
    validity_min_steps: int | None = field(default=None, metadata={"help": "smoke tests only: fewer optimiser "
                                                                           "steps of the learned validity model"})
    out: str = field(default="runs/leaderboard", metadata={"help": "per-job results (reused by reruns)"})
    only: str = field(default="", metadata={"help": "comma list of job names to compute here (empty: all)"})
    only_kind: str = field(default="", metadata={"help": "comma list of kinds to compute here: "
                                                        + ", ".join(KINDS)})
    report_only: bool = field(default=False, metadata={"help": "only write the report from the stored jobs"})
    threads: int = field(default=1, metadata={"help": "torch threads"})
    progress: bool = field(default=False, metadata={"help": "progress bars"})
    quick: bool = field(default=False, metadata={"help": "tiny budgets (smoke test)"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = field(default="", metadata={"help": "result files leaderboard_<name>.*"})

    def __post_init__(self) -> None:
        if self.quick:
            self.seeds, self.max_assemblies, self.time_budget_ms = (0, 1), 6, 50.0
            self.bc_train, self.bc_val, self.bc_epochs, self.bc_patience = 20, 6, 1, 1
            self.rl_steps, self.rl_pool, self.rl_val, self.rl_eval_every, self.rl_envs = 128, 20, 4, 64, 4
            self.validity_min_steps = 100
        bad = [k for k in (x.strip() for x in self.only_kind.split(",")) if k and k not in KINDS]
        if bad:
            raise SystemExit(f"--only-kind {','.join(bad)}: not a kind; use some of {', '.join(KINDS)}")


# ------------------------------------------------------------------------------------------ data
@functools.cache
def _dataset_splits(path: str) -> dict:
    import experts

    data = experts.load_dataset(path)
    train, val, test = data.split((0.6, 0.2, 0.2), seed=0)
    return {"train": train, "val": val, "test": test}


@functools.cache
def _suite_split(suite: str, split: str):
    import experts

    return experts.load_suite(suite, split, progress=False)


def _loader(args: Args):
    """``load(suite, split, progress=...)`` for :func:`agents.benchmark`: the suite's splits (each loaded
    once per process), or the ``--dataset`` split."""
    if args.dataset:
        return lambda suite, split, progress=False: _dataset_splits(args.dataset)[split]
    return lambda suite, split, progress=False: _suite_split(suite, split)


def _source(args: Args) -> str:
    return args.dataset or args.suite


# ------------------------------------------------------------------------------------------ jobs
def _benchmark(args: Args, what, name: str, **changes) -> dict:
    import agents

    res = agents.benchmark(what, _source(args), splits=args.splits, load=_loader(args), name=name,
                           max_assemblies=args.max_assemblies, episode_seed=args.episode_seed,
                           search={"time_budget_s": args.time_budget_ms / 1000.0}, progress=args.progress,
                           **changes)
    return res.to_dict()


def job_expert(args: Args) -> dict:
    load = _loader(args)
    records = [r for s in args.splits for r in load(_source(args), s)[: args.max_assemblies]]
    return {"benchmark": _benchmark(args, ExpertPlan(records), "expert", modes=("greedy",), control=False)}


def job_masked_random(args: Args) -> dict:
    from agents import MaskedRandomPolicy

    return {"benchmark": _benchmark(args, MaskedRandomPolicy(args.episode_seed), "masked-random",
                                    modes=("greedy",), control=True)}


def job_trained(args: Args, name: str, seed: int) -> dict:
    fit = trainer(name, args)
    trained: list[dict] = []

    def train(train_records, val_records, seed: int = 0):
        policy = fit(train_records, val_records, seed=seed)
        trained.append({"seed": seed, **policy.leaderboard_training})
        return policy

    return {"benchmark": _benchmark(args, train, name, seeds=(seed,), control=False), "training": trained[0]}


def _budget_key(args: Args, kind: str) -> dict:
    key = {"source": _source(args), "splits": list(args.splits), "max_assemblies": args.max_assemblies,
           "time_budget_ms": args.time_budget_ms, "episode_seed": args.episode_seed, "cache": CACHE_VERSION}
    if kind == "bc":
        key.update(bc=[args.bc_train, args.bc_val, args.bc_epochs, args.bc_patience])
        if args.validity_min_steps is not None:
            key.update(validity_min_steps=args.validity_min_steps)
    elif kind == "rl":
        key.update(rl=[args.rl_steps, args.rl_pool, args.rl_val, args.rl_eval_every, args.rl_envs])
    return key


def jobs(args: Args) -> list[tuple[str, str, dict, object]]:
    """``(job name, kind, key, fn)`` of every job: the untrained rows, then the trained ones seed by seed."""
    out = [("expert", "expert", _budget_key(args, "expert"), lambda: job_expert(args)),
           ("masked-random", "masked-random", _budget_key(args, "masked-random"), lambda: job_masked_random(args))]
    for s in args.seeds:  # seed by seed: a run cut short has every row on its first seeds
        for spec in AGENTS:
            if spec.kind in ("bc", "rl"):
                out.append((f"{spec.name}-s{s}", spec.kind, {**_budget_key(args, spec.kind), "seed": s},
                            functools.partial(job_trained, args, spec.name, s)))
    return out


def _timed(fn, command: str) -> dict:
    """``fn()`` with the command that computed it, its wall time and the machine's load around it."""
    t0, load0 = time.perf_counter(), os.getloadavg()
    out = fn()
    return {**out, "command": command, "seconds": time.perf_counter() - t0,
            "load_average": {"start": list(load0), "end": list(os.getloadavg())}}


def run(args: Args, command: str) -> dict:
    """Every job's result (computed here when selected, or reused from ``--out``), the machine's load."""
    from benchmarks.code_version import code_version

    kinds = {k.strip() for k in args.only_kind.split(",") if k.strip()}
    t0, load0 = time.perf_counter(), os.getloadavg()
    results = {}
    for name, kind, key, fn in jobs(args):
        if kinds and kind not in kinds and not args.report_only:
            stored = C.read_json(os.path.join(args.out, "jobs", f"{name}.json"))
            if stored is not None and stored.get("key") == C.job_key(key):
                results[name] = stored["result"]
            continue
        out = C.cached_job(args, name, key, functools.partial(_timed, fn, command))
        if out is not None:
            results[name] = out
    return {"code_version": code_version(), "source": _source(args), "jobs": results,
            "load_average": {"start": list(load0), "end": list(os.getloadavg())},
            "seconds": time.perf_counter() - t0}


def main(argv=None) -> int:
    args = C.parse_args(Args, argv, __doc__.split("\n")[0])
    C.setup(args.threads)
    command = C.command_line("benchmarks.leaderboard", argv)
    res = C.as_plain(run(args, command))
    rows = leaderboard_rows(args, res, command)
    res = {"code_version": res["code_version"], "source": res["source"], "load_average": res["load_average"],
           "seconds": res["seconds"], "rows": rows, "jobs": res["jobs"]}
    name = C.result_name("leaderboard", args.name or ("quick" if args.quick else ""))
    C.write_outputs(name, args, res, markdown(args, res), None, command)
    missing = [a.name for a in AGENTS if not any(r["agent"] == a.name for r in rows)]
    if missing:
        print(f"leaderboard: no stored result yet for {', '.join(missing)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
