"""BC against RL on the 3D level (issue 21): MaskablePPO with the graph extractor and behaviour cloning on frames3d-v0.

Both learn from the feasible records of the suite's ``train`` split (3-7 parts; or of ``--dataset``, split by a seed)
and are measured on the same feasible ``test`` assemblies (the split's infeasible 10% left out: no policy completes
them), greedy, in ``AssemblySeq3D-v0``:

* **MaskablePPO + graph** (:func:`agents.train_rl`, the compact relational network reading the 3D graph, defaults
  of :class:`agents.RLConfig` but ``eval_every``), ``--rl-steps`` env steps per seed on episodes of the training
  assemblies; its learning curve is the greedy success on the feasible ``val`` assemblies every ``--eval-every``
  env steps (evaluated after the update, at the start of the next rollout); the checkpoint with the best val
  success (ties: the earliest) is evaluated on ``test`` once. It is given the env's action mask during training
  and at test (privileged: the validity table's facts at every step) and the episodes' sparse reward.
* **BC** (:func:`agents.train_bc` with ``validity=False``: the relational network on the 3D graph, acting on its
  own head -- ``train_bc``'s default on this level until main's d43b7b5, which adds the 3D validity model, not
  measured here -- early stopping on the val records), given the expert's demonstrations (every optimal next part
  of every expert state); evaluated greedy with the env's action mask (the same privilege as MaskablePPO) and
  without it (its own choices only).
* **BC, the defaults** (``agents.train_bc(train, val_dataset=val)``: the relational network and the 3D validity
  model, GIVEN the stability rule and the hold budget), acting as a user gets it: it plans each episode once,
  model-only (no env mask, no table), and follows the plan (:mod:`benchmarks._bc_vs_rl_frames3d_default`).

Rates come with 95% intervals: Wilson intervals over the test episodes per seed, Student's t over the seeds for
the mean. Writes ``benchmarks/results/bc_vs_rl_frames3d.{json,md}`` and ``bc_vs_rl_frames3d_curve.png``; models'
per-job results go to ``--out`` (reused by reruns with the same settings; ``--only rl_0,bc_0`` selects jobs, so
two processes can share the work on two cores)::

    nice -n 10 .venv/bin/python -m benchmarks.bc_vs_rl_frames3d --only rl_0,rl_1,rl_2 &
    nice -n 10 .venv/bin/python -m benchmarks.bc_vs_rl_frames3d --only bc_0,bc_1,bc_2
    .venv/bin/python -m benchmarks.bc_vs_rl_frames3d --report-only

The committed ``bc_vs_rl_frames3d`` ran so, with ``OPTS="--train-records 500 --val-episodes 100 --test-episodes 500
--rl-steps 15000 --eval-every 2500 --bc-epochs 10"`` (the budget of a machine at load 10-14) added to each of the
three commands; ``bc_vs_rl_frames3d_long`` (one seed, 50,000 env steps; ``bc_0`` copied from the first run's jobs)
with ``$OPTS --rl-steps 50000 --seeds 0 --name long --out runs/bc_vs_rl_frames3d_long --only rl_0``, then
``--report-only`` with the same options.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field

try:
    from benchmarks import _bc_vs_rl_frames3d_default as D
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/bc_vs_rl_frames3d.py: run it from the repository root as "
                     "`python -m benchmarks.bc_vs_rl_frames3d`") from None


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``)."""

    suite: str = field(default="frames3d-v0", metadata={"help": "cached benchmark suite (experts.load_suite)"})
    dataset: str = field(default="", metadata={"help": "a frames3d expert dataset instead of the suite: split "
                                                       "0.8 / 0.1 / 0.1 into train / val / test by --split-seed"})
    split_seed: int = 0
    train_records: int = field(default=0, metadata={"help": "first records of the train split (0: all)"})
    val_episodes: int = field(default=0, metadata={"help": "feasible val assemblies per curve point (0: all)"})
    test_episodes: int = field(default=0, metadata={"help": "first feasible test assemblies evaluated (0: all)"})
    rl_steps: int = field(default=50_000, metadata={"help": "MaskablePPO env steps per seed"})
    eval_every: int = field(default=5_000, metadata={"help": "env steps between val evaluations"})
    n_envs: int = 16
    max_parts: int = field(default=7, metadata={"help": "the envs' part slots (the splits hold 3-7 parts)"})
    seeds: tuple[int, ...] = (0, 1, 2)
    bc_epochs: int = field(default=33, metadata={"help": "BC epochs at most (TrainConfig's default)"})
    threads: int = 1
    out: str = field(default="runs/bc_vs_rl_frames3d", metadata={"help": "models and per-job results"})
    only: str = field(default="", metadata={"help": "comma list of jobs to compute (rl_<seed>, bc_<seed>, "
                                                     "bcdef_<seed>)"})
    report_only: bool = False
    progress: bool = False
    quick: bool = field(default=False, metadata={"help": "tiny budgets (smoke test)"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = ""

    def __post_init__(self) -> None:
        if self.quick:
            self.train_records, self.val_episodes, self.rl_steps, self.eval_every = 40, 8, 128, 64
            self.n_envs, self.seeds, self.bc_epochs = 4, (0,), 1


# ------------------------------------------------------------------------------------------ data
def load_splits(args: Args):
    """``(train, val, test, robot)``: feasible records of the three splits (cut to ``--train-records``,
    ``--val-episodes`` and ``--test-episodes``) and the robot they were labelled for."""
    import experts
    from asp_gym.sim.robot import get_robot

    if args.dataset:
        data = experts.load_dataset(args.dataset)
        parts = data.split((0.8, 0.1, 0.1), seed=args.split_seed)
    else:
        parts = [experts.load_suite(args.suite, s, progress=False) for s in ("train", "val", "test")]
    train, val, test = ([r for r in p if r.feasible] for p in parts)
    if args.train_records:
        train = train[: args.train_records]
    if args.val_episodes:
        val = val[: args.val_episodes]
    if args.test_episodes:
        test = test[: args.test_episodes]
    if not (train and val and test):
        raise SystemExit(f"bc_vs_rl_frames3d: empty split (train {len(train)}, val {len(val)}, test {len(test)})")
    if {getattr(r.assembly, "level", "flat") for r in train} != {"frames3d"}:
        raise SystemExit("bc_vs_rl_frames3d: the records are not of the frames3d level")
    return train, val, test, get_robot(getattr(parts[0], "robot", None))


def stats(s) -> dict:
    """An :class:`~agents.EpisodeStats` as plain numbers, with Wilson 95% intervals of the three rates."""
    from agents.intervals import wilson_interval

    out = {"episodes": s.episodes, "by_size": s.by_size}
    for key in ("success_rate", "dead_end_rate", "invalid_rate"):
        rate = getattr(s, key)
        out[key] = rate
        out[key.replace("rate", "ci95")] = wilson_interval(round(rate * s.episodes), s.episodes)
    return out


# ------------------------------------------------------------------------------------------ RL
def _val_callback(val, eval_every: int, env_kwargs: dict, robot):
    """An SB3 callback: greedy val success every ``eval_every`` env steps (at a rollout's start, so after the
    update), keeping the weights of each point (``.curve``, ``.states``)."""
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.rl import RLPolicy, evaluate_rl

    class ValCurve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.curve, self.states, self.next_eval, self.eval_seconds = [], [], 0, 0.0
            self.t0, self.acting = 0.0, None

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()
            self.acting = RLPolicy(self.model, "maskable_ppo", None, network=None, env_options={}, robot=robot,
                                   level="frames3d")

        def evaluate(self) -> None:
            te = time.perf_counter()
            train_seconds = te - self.t0 - self.eval_seconds
            s = evaluate_rl(self.acting, val, env_kwargs=env_kwargs)
            self.eval_seconds += time.perf_counter() - te
            self.curve.append({"timesteps": int(self.num_timesteps), "train_seconds": train_seconds,
                               "success_rate": s.success_rate, "dead_end_rate": s.dead_end_rate,
                               "invalid_rate": s.invalid_rate})
            self.states.append({k: v.detach().clone() for k, v in self.model.policy.state_dict().items()})

        def _on_rollout_start(self) -> None:
            if self.num_timesteps >= self.next_eval:
                self.evaluate()
                while self.next_eval <= self.num_timesteps:
                    self.next_eval += eval_every

        def _on_step(self) -> bool:
            return True

    return ValCurve()


def job_rl(args: Args, splits, seed: int) -> dict:
    """MaskablePPO + graph for one seed: the val curve, the selected checkpoint's test result."""
    from pathlib import Path

    from agents import RLConfig, train_rl
    from agents.rl import evaluate_rl

    train, val, test, robot = splits
    env_kwargs = {"max_parts": args.max_parts, "robot": robot}
    cfg = RLConfig(total_timesteps=args.rl_steps, n_envs=args.n_envs, seed=seed, eval_every=0,
                   progress=args.progress, num_threads=args.threads)
    cb = _val_callback(val, args.eval_every, env_kwargs, robot)
    t0, load = time.perf_counter(), os.getloadavg()
    pol = train_rl("maskable_ppo", train, env_kwargs=env_kwargs, config=cfg, callback=cb)
    wall = time.perf_counter() - t0
    during = cb.eval_seconds  # val evaluations inside the training time
    pol.model.policy.set_training_mode(False)
    if not cb.curve or cb.curve[-1]["timesteps"] != pol.train_info["timesteps"]:
        cb.evaluate()  # the final weights
    best = max(range(len(cb.curve)), key=lambda i: (cb.curve[i]["success_rate"], -i))
    pol.model.policy.load_state_dict(cb.states[best])
    pol.save(Path(args.out) / "models" / f"rl_{seed}.pt")
    test_stats = stats(evaluate_rl(pol, test, env_kwargs=env_kwargs))
    info = pol.train_info
    return {"seed": seed, "timesteps": info["timesteps"], "wall_seconds": wall,
            "train_seconds": info["train_seconds"] - during, "val_eval_seconds": cb.eval_seconds,
            "steps_per_s": info["timesteps"] / max(info["train_seconds"] - during, 1e-9),
            "train_episodes": info["train_episodes"], "train_successes": info["train_successes"],
            "curve": cb.curve, "selected": cb.curve[best], "test": test_stats, "network": info["network"],
            "config": pol.config.to_dict(), "load": [load, os.getloadavg()]}


# ------------------------------------------------------------------------------------------ BC
class BatchedGreedyBC:
    """A BC policy's greedy actions (``BCPolicy(model, mode="greedy", use_action_mask=masked).act``) for a batch of
    episodes in one network pass (:func:`agents.rl.evaluate_rl` steps them in lockstep): the most probable
    unplaced part (among the env's valid actions when ``masked``). The smoke test checks it against
    ``BCPolicy.act`` episode by episode.
    """

    def __init__(self, bc, masked: bool) -> None:
        self.bc, self.masked, self.robot = bc, masked, bc.robot
        self._tensors: dict = {}

    def act_batch(self, observations, infos):
        import numpy as np

        from agents.graph_data import AssemblyTensors, collate, state_of_obs

        assemblies = [getattr(i["assembly"], "assembly", i["assembly"]) for i in infos]
        tensors = [self._tensors.get(a) for a in assemblies]
        for k, a in enumerate(assemblies):
            if tensors[k] is None:
                tensors[k] = self._tensors[a] = AssemblyTensors.from_assembly(a, self.robot)
        states = [state_of_obs(o) for o in observations]
        batch = collate(tensors, list(range(len(tensors))), states, features=self.bc.model.config.features)
        probs = self.bc.model.predict_dense(batch).numpy()
        actions = []
        for k, (a, s, info) in enumerate(zip(assemblies, states, infos, strict=True)):
            n = a.num_parts
            free = np.array([not (s >> i) & 1 for i in range(n)], dtype=bool)
            mask = free & np.asarray(info["action_mask"][:n]).astype(bool) if self.masked else free
            mask = mask if mask.any() else free
            actions.append(int(np.argmax(np.where(mask, probs[k, :n], -np.inf))) if mask.any() else 0)
        return np.asarray(actions)


def job_bc(args: Args, splits, seed: int) -> dict:
    """BC (the relational network, no validity model) for one seed, early stopping on the val records: greedy on
    val and test, with and without the env's action mask."""
    from pathlib import Path

    import gymnasium as gym

    import agents
    import asp_gym  # noqa: F401  (registers the envs)
    from agents.rl import evaluate_rl

    train, val, test, _ = splits
    t0, load = time.perf_counter(), os.getloadavg()
    pol = agents.train_bc(train, validity=False, val_dataset=val, train=agents.TrainConfig.thesis(), seed=seed,
                          epochs=args.bc_epochs, progress=args.progress, num_threads=args.threads)
    wall = time.perf_counter() - t0
    pol.save(Path(args.out) / "models" / f"bc_{seed}.pt")
    kw = {"max_parts": args.max_parts, "robot": pol.robot}
    out = {"seed": seed, "wall_seconds": wall, "epochs": len(pol.train_info["history"]),
           "train_states": pol.train_info.get("num_train_samples"), "network": pol.config.to_dict()}
    for masked in (True, False):
        tag = "masked" if masked else "unmasked"
        for name, items in (("val", val), ("test", test)):
            out[f"{name}_{tag}"] = stats(evaluate_rl(BatchedGreedyBC(pol, masked), items, env_kwargs=kw))
    if args.quick:  # the batched greedy policy acts as BCPolicy.act does
        env = gym.make("AssemblySeq3D-v0", **kw)
        for masked in (True, False):
            one = agents.evaluate(agents.BCPolicy(pol.model, mode="greedy", use_action_mask=masked, robot=pol.robot),
                                  env, assemblies=val)
            out[f"val_{'masked' if masked else 'unmasked'}_bcpolicy_act"] = stats(one)
    out["load"] = [load, os.getloadavg()]
    return out


# ------------------------------------------------------------------------------------------ run
def run(args: Args) -> dict:
    """Every job's result (computed, or reused from ``--out``), with the splits' sizes and the machine's load."""
    splits = load_splits(args)
    train, val, test, _ = splits
    key = {"suite": args.suite, "dataset": args.dataset, "split_seed": args.split_seed, "train": len(train),
           "val": len(val), "test": len(test), "max_parts": args.max_parts}
    res = {"suite": args.dataset or args.suite, "train_assemblies": len(train), "val_assemblies": len(val),
           "test_assemblies": len(test), "test_by_size": _by_size(test), "load_start": os.getloadavg(), "jobs": {}}
    for seed in args.seeds:
        rk = {**key, "seed": seed, "steps": args.rl_steps, "eval_every": args.eval_every, "n_envs": args.n_envs}
        out = C.cached_job(args, f"rl_{seed}", rk, lambda seed=seed: job_rl(args, splits, seed))
        if out is not None:
            res["jobs"][f"rl_{seed}"] = out
        bk = {**key, "seed": seed, "epochs": args.bc_epochs}
        out = C.cached_job(args, f"bc_{seed}", bk, lambda seed=seed: job_bc(args, splits, seed))
        if out is not None:
            res["jobs"][f"bc_{seed}"] = out
        out = C.cached_job(args, f"bcdef_{seed}", bk, lambda seed=seed: D.job_bc_default(args, splits, seed, stats))
        if out is not None:
            res["jobs"][f"bcdef_{seed}"] = out
    from benchmarks.code_version import code_version

    res["load_end"] = os.getloadavg()
    res["code"] = code_version()  # the library code every reused job was computed with (cached_job checks it)
    return res


def _by_size(records) -> dict[int, int]:
    sizes: dict[int, int] = {}
    for r in records:
        sizes[r.num_parts] = sizes.get(r.num_parts, 0) + 1
    return dict(sorted(sizes.items()))


# ------------------------------------------------------------------------------------------ report
def _mean_ci(values) -> str:
    """``mean [low, high]`` over the seeds (Student's t, 95%)."""
    from agents.intervals import t_interval

    values = list(values)
    if len(values) == 1:  # no spread over seeds to estimate: the per-seed Wilson interval is the one to read
        return f"{values[0]:.3f} (1 seed)"
    t = t_interval(values)  # a rate: the interval shown clipped to [0, 1]
    return "-" if t is None else f"{t[0]:.3f} [{max(t[1], 0.0):.3f}, {min(t[2], 1.0):.3f}]"


def _per_seed(rows) -> str:
    return "; ".join(f"{r['success_rate']:.3f} [{r['success_ci95'][0]:.3f}, {r['success_ci95'][1]:.3f}]"
                     for r in rows)


def _rows(res: dict) -> list[list[str]]:
    jobs = res["jobs"]
    rl = [jobs[k] for k in sorted(jobs) if k.startswith("rl_")]
    bc = [jobs[k] for k in sorted(jobs) if k.startswith("bc_")]
    rows = []
    if rl:
        tests = [j["test"] for j in rl]
        rows.append(["MaskablePPO + graph (selected on val)", "env's action mask (privileged), sparse reward",
                     str(len(rl)), _mean_ci([t["success_rate"] for t in tests]),
                     _mean_ci([t["dead_end_rate"] for t in tests]), _mean_ci([t["invalid_rate"] for t in tests]),
                     f"{sum(j['timesteps'] for j in rl) / len(rl):,.0f}",
                     f"{sum(j['train_seconds'] for j in rl) / len(rl):,.0f}", _per_seed(tests)])
    for tag, given in (("masked", "demonstrations + env's action mask (privileged)"), ("unmasked", "demonstrations")):
        if bc:
            tests = [j[f"test_{tag}"] for j in bc]
            rows.append([f"BC, relational, greedy {tag}", given, str(len(bc)),
                         _mean_ci([t["success_rate"] for t in tests]), _mean_ci([t["dead_end_rate"] for t in tests]),
                         _mean_ci([t["invalid_rate"] for t in tests]), "-",
                         f"{sum(j['wall_seconds'] for j in bc) / len(bc):,.0f}", _per_seed(tests)])
    default = [jobs[k] for k in sorted(jobs) if k.startswith("bcdef_")]
    if default:
        rows.append(D.row(default, _mean_ci, _per_seed))
    return rows


def _load(job: dict) -> str:
    if "load" not in job:
        return "; load not recorded"
    return f"; load (1 min) {job['load'][0][0]:.1f} at start, {job['load'][1][0]:.1f} at end"


def _curve_figure(res: dict):
    plt = C.plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    jobs = res["jobs"]
    for k in sorted(jobs):
        if k.startswith("rl_"):
            c = jobs[k]["curve"]
            ax.plot([p["timesteps"] for p in c], [p["success_rate"] for p in c], marker="o", ms=3,
                    label=f"MaskablePPO + graph, seed {jobs[k]['seed']} (val)")
    bc = [jobs[k] for k in sorted(jobs) if k.startswith("bc_")]
    for tag, style in (("masked", "--"), ("unmasked", ":")):
        if bc:
            mean = sum(j[f"val_{tag}"]["success_rate"] for j in bc) / len(bc)
            ax.axhline(mean, ls=style, color="k", label=f"BC greedy {tag} (val, mean of {len(bc)} seeds)")
    default = [jobs[k] for k in sorted(jobs) if k.startswith("bcdef_")]
    if default:
        mean = sum(j["val"]["success_rate"] for j in default) / len(default)
        ax.axhline(mean, ls="-.", color="tab:green", label=f"BC defaults, plans (val, mean of {len(default)} seeds)")
    ax.set_xlabel("env steps")
    ax.set_ylabel("greedy success on val (feasible)")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("frames3d-v0: MaskablePPO + graph extractor against BC")
    return fig


def report(args: Args, res: dict):
    """(Markdown, figures) of the result."""
    if not res["jobs"]:
        print("bc_vs_rl_frames3d: no job computed or stored; nothing to report")
        return None
    heads = ["method", "given", "seeds", "test success", "dead end", "invalid", "env steps", "train s",
             "success per seed [Wilson 95%]"]
    seeds = sorted({j["seed"] for j in res["jobs"].values()})
    lines = [
        "# BC against RL on the 3D level (frames3d-v0)", "",
        f"Training: the first {res['train_assemblies']:,} feasible records of `{res['suite']}` train (3-7 parts; "
        f"a subset, labelled); curve and selection: the first {res['val_assemblies']} feasible `val` assemblies; test: "
        f"the first {res['test_assemblies']} feasible `test` assemblies (by size {res['test_by_size']}), each evaluated once "
        f"per reported row, greedy, in `AssemblySeq3D-v0` (max_parts={args.max_parts}). Seeds {seeds}.", "",
        f"MaskablePPO: {args.rl_steps:,} env steps per seed, {args.n_envs} envs, RLConfig defaults otherwise; val "
        f"every {args.eval_every:,} steps, the best val checkpoint tested. BC: `train_bc(validity=False)` (the "
        f"relational network on the 3D graph, greedy on its own head; no validity model), at most {args.bc_epochs} "
        f"epochs, early stopping on the val records.", "",
        "Rates: mean over seeds with Student's t 95% interval (clipped to [0, 1]); per seed the Wilson 95% interval "
        "over the test episodes. 'train s' is training wall time per seed (RL: without the val evaluations; BC: "
        "with its validation), niced, on 2 cores shared with other work: the machine's load during each job is "
        f"listed below where the job recorded it; load when this report was assembled "
        f"{tuple(round(x, 1) for x in res['load_start'])}.", "",
        C.md_table(heads, _rows(res), align="llrlllrrl"), "",
    ]
    for k in sorted(res["jobs"]):
        j = res["jobs"][k]
        if k.startswith("rl_"):
            sel = j["selected"]
            lines.append(f"- {k}: selected at {sel['timesteps']:,} env steps (val success {sel['success_rate']:.3f}); "
                         f"{j['steps_per_s']:.0f} env steps/s; {j['train_episodes']:,} training episodes, "
                         f"{j['train_successes']:,} successful{_load(j)}")
        elif k.startswith("bcdef_"):
            lines.append(f"- {k}: {j['epochs']} epochs, {j['wall_seconds']:.0f} s; val success of its plans "
                         f"{j['val']['success_rate']:.3f}{_load(j)}")
        else:
            lines.append(f"- {k}: {j['epochs']} epochs, {j['wall_seconds']:.0f} s; val greedy masked "
                         f"{j['val_masked']['success_rate']:.3f}, unmasked {j['val_unmasked']['success_rate']:.3f}"
                         f"{_load(j)}")
    return "\n".join(lines), {"curve.png": _curve_figure(res)}


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.bc_vs_rl_frames3d", Args, argv, __doc__.split("\n\n")[0], run, report)


if __name__ == "__main__":
    main()
    sys.exit(0)
