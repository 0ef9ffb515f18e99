"""Where the time of RL training goes (issue 23): env steps per second and a breakdown per component.

Prints and saves ``benchmarks/results/profile_rl.{json,md}`` (``--quick``: ``profile_rl_quick.*``;
``--results-dir`` redirects them). For each arm (``<algo>_<extractor>``, as in
:mod:`benchmarks.bc_vs_rl`) it runs :func:`agents.train_rl` on dataset-backed envs (no held-out
evaluation) and times, through an SB3 callback that wraps the model's own methods:

* **rollout**: the vector env's ``step`` (envs, resets and SB3's ``DummyVecEnv`` copies) and the policy's
  inference (``policy.forward`` / ``predict``), split into the features extractor (for the graph
  extractor: the observation -> dense batch conversion, the cache of state-independent surface
  embeddings where the extractor has one, and the graph network) and the heads; the rest of
  ``collect_rollouts`` is SB3 overhead (buffers, tensor conversion);
* **update** (``train``): the forward pass (``evaluate_actions``; extractor, network, value head as
  above), the optimizer step, and the rest (loss, ``backward``, minibatch sampling: SB3);
* **other**: what ``learn`` spends outside both (callbacks, logging).

Run on the machine it describes (the load average at the start is in the result)::

    .venv/bin/python -m benchmarks.profile_rl
"""

from __future__ import annotations

import os
import time
from collections import defaultdict
from dataclasses import dataclass, field
from functools import wraps
from typing import Any

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/profile_rl.py: run it from the repository root as "
                     "`python -m benchmarks.profile_rl`") from None

ARMS = ("maskable_ppo_graph", "ppo_graph", "dqn_graph", "maskable_ppo_mlp")


@dataclass
class Args:
    """Budget of the benchmark."""

    dataset: str = field(default="runs/data/default20k", metadata={"help": "expert dataset (its feasible 3-7 "
                                                                          "part records are the training episodes)"})
    max_assemblies: int = field(default=4000, metadata={"help": "records used at most"})
    arms: tuple[str, ...] = field(default=ARMS, metadata={"help": f"<algo>_<extractor> runs, of {ARMS}"})
    steps: int = field(default=8192, metadata={"help": "env steps per arm"})
    n_envs: int = field(default=0, metadata={"help": "parallel envs (0: RLConfig's default)"})
    batch_size: int = field(default=0, metadata={"help": "PPO minibatch / DQN batch (0: RLConfig's default)"})
    n_epochs: int = field(default=0, metadata={"help": "PPO epochs per rollout (0: RLConfig's default)"})
    n_steps: int = field(default=0, metadata={"help": "PPO steps per env per rollout (0: RLConfig's default)"})
    threads: int = field(default=1, metadata={"help": "torch threads"})
    seed: int = field(default=0, metadata={"help": "seed of the subset and the models"})
    quick: bool = field(default=False, metadata={"help": "tiny budgets (smoke test)"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = field(default="", metadata={"help": "result files profile_rl_<name>.*"})

    def __post_init__(self) -> None:
        unknown = sorted(set(self.arms) - set(ARMS))
        if unknown:
            raise SystemExit(f"--arms: {unknown} are not among {list(ARMS)}")
        if self.quick:
            self.steps, self.max_assemblies, self.arms = 256, 60, ("maskable_ppo_graph", "dqn_graph")


class Profiler:
    """Inclusive wall time per (phase, method) of an SB3 model, by wrapping its methods in place."""

    def __init__(self) -> None:
        self.seconds: dict[tuple[str, str], float] = defaultdict(float)
        self.calls: dict[tuple[str, str], int] = defaultdict(int)
        self.phase = "other"

    def wrap(self, obj: Any, method: str, name: str, phase: str | None = None) -> None:
        """Time ``obj.method`` as ``name`` (and, with ``phase``, run it as that phase)."""
        fn = getattr(obj, method, None)
        if fn is None:
            return

        @wraps(fn)
        def timed(*args, **kwargs):
            before = self.phase
            if phase is not None:
                self.phase = phase
            key = (self.phase, name)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds[key] += time.perf_counter() - t0
                self.calls[key] += 1
                self.phase = before

        setattr(obj, method, timed)

    def attach(self, model) -> None:
        self.wrap(model, "collect_rollouts", "total", phase="rollout")
        self.wrap(model, "train", "total", phase="update")
        self.wrap(model.env, "step_wait", "env step")
        policy = model.policy
        self.wrap(policy, "forward", "policy")
        self.wrap(policy, "predict", "policy")
        self.wrap(policy, "evaluate_actions", "policy")
        self.wrap(policy, "predict_values", "value head")
        self.wrap(policy.optimizer, "step", "optimizer step")
        for net in (policy, getattr(policy, "q_net", None), getattr(policy, "q_net_target", None)):
            if net is None:
                continue
            fe = getattr(net, "features_extractor", None)
            if fe is not None and not getattr(fe, "_profiled", False):
                fe._profiled = True
                self.wrap(fe, "forward", "features extractor")
                network = getattr(fe, "network", None)
                if network is not None:
                    self.wrap(network, "embed_dense", "graph network")
                if getattr(fe, "cache", None) is not None:
                    self.wrap(fe.cache, "lookup", "surface cache")
        mlp = getattr(policy, "mlp_extractor", None)
        if mlp is not None:
            self.wrap(mlp, "forward_critic", "value head")
        if getattr(policy, "value_net", None) is not None:
            self.wrap(policy.value_net, "forward", "value head")

    def breakdown(self, learn_seconds: float) -> dict[str, float]:
        """Exclusive seconds per component (inclusive timers minus the timers nested in them)."""
        s = self.seconds
        out: dict[str, float] = {}
        for phase in ("rollout", "update"):
            total = s[(phase, "total")]
            fe, net, cache = s[(phase, "features extractor")], s[(phase, "graph network")], s[(phase, "surface cache")]
            policy, value = s[(phase, "policy")], s[(phase, "value head")]
            out[f"{phase}: obs to dense batch" if net else f"{phase}: features extractor"] = fe - net - cache
            if net:
                out[f"{phase}: graph network"] = net
            if cache:
                out[f"{phase}: surface cache (lookups, misses computed)"] = cache
            out[f"{phase}: value head"] = value
            out[f"{phase}: policy, other"] = max(policy - fe - value, 0.0)
            if phase == "rollout":
                out["rollout: env step"] = s[(phase, "env step")]
                out["rollout: SB3 overhead"] = total - policy - s[(phase, "env step")]
            else:
                out["update: optimizer step"] = s[(phase, "optimizer step")]
                out["update: loss, backward, SB3"] = total - policy - s[(phase, "optimizer step")]
        out["other (callbacks, logging)"] = learn_seconds - s[("rollout", "total")] - s[("update", "total")]
        return out


class _ProfileCallback:
    """An SB3 callback that attaches a :class:`Profiler` when training starts (built lazily: SB3 is
    imported only when an arm runs)."""

    def __new__(cls, profiler: Profiler):
        from stable_baselines3.common.callbacks import BaseCallback

        class Attach(BaseCallback):
            def _on_training_start(self) -> None:
                profiler.attach(self.model)
                self.t0 = time.perf_counter()

            def _on_step(self) -> bool:
                return True

            def _on_training_end(self) -> None:
                profiler.learn_seconds = time.perf_counter() - self.t0

        return Attach()


def run_arm(arm: str, train, args: Args) -> dict:
    """Train one arm for ``args.steps`` env steps under the profiler."""
    from agents.rl import RLConfig, train_rl

    algo, extractor = arm.rsplit("_", 1)
    changes = {k: getattr(args, k) for k in ("batch_size", "n_epochs", "n_steps") if getattr(args, k)}
    cfg = RLConfig(total_timesteps=args.steps, n_envs=args.n_envs or None, seed=args.seed, extractor=extractor,
                   eval_every=0, progress=False, num_threads=args.threads, **changes)
    prof = Profiler()
    t0, c0 = time.perf_counter(), time.process_time()
    pol = train_rl(algo, train, config=cfg, callback=_ProfileCallback(prof))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    learn = getattr(prof, "learn_seconds", wall)
    parts = prof.breakdown(learn)
    info = pol.train_info
    c = pol.config
    return {"algo": algo, "extractor": extractor, "n_envs": c.n_envs, "batch_size": c.batch_size,
            "n_epochs": c.n_epochs, "n_steps": c.n_steps, "timesteps": info["timesteps"],
            "train_seconds": info["train_seconds"], "steps_per_s": info["steps_per_s"], "learn_seconds": learn,
            "wall_seconds": wall, "cpu_seconds": cpu, "steps_per_cpu_s": info["timesteps"] / max(cpu, 1e-9), "seconds": parts, "share": {k: v / max(learn, 1e-9) for k, v in parts.items()},
            "calls": {f"{p}: {n}": c for (p, n), c in prof.calls.items()}}


def run(args: Args) -> dict:
    import experts

    load = list(os.getloadavg())
    data = experts.load_dataset(args.dataset).feasible_only().filter(lambda r: 3 <= r.num_parts <= 7)
    if args.max_assemblies < len(data):
        frac = args.max_assemblies / len(data)
        data = data.split((frac, 1.0 - frac), seed=args.seed)[0]
    arms = {arm: run_arm(arm, data, args) for arm in args.arms}
    return {"dataset": args.dataset, "train_assemblies": len(data), "load_average_start": load,
            "load_average_end": list(os.getloadavg()), "cpu_count": os.cpu_count(), "arms": arms}


def report(args: Args, res: dict) -> tuple[str, None]:
    lines = [f"# Where RL training time goes ({res['train_assemblies']} training assemblies, {args.steps} env "
             f"steps per arm, {args.threads} torch thread(s))", "",
             f"Load average at the start {res['load_average_start'][0]:.1f}, at the end "
             f"{res['load_average_end'][0]:.1f} ({res['cpu_count']} CPUs).", ""]
    rows = [[arm, r["n_envs"], r["batch_size"], r["n_epochs"], f"{r['steps_per_s']:.0f}",
             f"{r['steps_per_cpu_s']:.0f}", f"{r['learn_seconds']:.1f}"] for arm, r in res["arms"].items()]
    lines += [C.md_table(["arm", "envs", "batch", "epochs", "env steps/s", "env steps per CPU s", "learn [s]"], rows),
              "", "Env steps per CPU second (process time, one torch thread) are less sensitive to the load than "
              "wall-clock rates.", ""]
    for arm, r in res["arms"].items():
        lines += [f"## {arm}", ""]
        items = sorted(r["seconds"].items(), key=lambda kv: -kv[1])
        lines += [C.md_table(["component", "seconds", "share"],
                             [[k, f"{v:.2f}", f"{100 * r['share'][k]:.1f}%"] for k, v in items if v > 0.0005]), ""]
    return "\n".join(lines), None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.profile_rl", Args, argv, __doc__.split("\n")[0], run, report)


if __name__ == "__main__":
    main()
