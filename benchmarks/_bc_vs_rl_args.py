"""The arguments of :mod:`benchmarks.bc_vs_rl` (one dataclass, the command line's ``--field-name`` flags): the
one module the script, its jobs (:mod:`benchmarks._bc_vs_rl_jobs`) and its report
(:mod:`benchmarks._bc_vs_rl_report`) all read them from."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Args"]


@dataclass
class Args:
    """The benchmark's settings; each field is the flag ``--field-name``, its help in the field's metadata."""

    dataset: str = field(default="runs/data/default20k", metadata={"help": "expert dataset (asp-gym generate)"})
    out: str = field(default="runs/bc_vs_rl", metadata={"help": "models and per-job results"})
    test_assemblies: int = field(default=500, metadata={"help": "held-out feasible assemblies (3-7 parts)"})
    demos: tuple[int, ...] = field(default=(100, 400, 1600), metadata={
        "help": "numbers of demonstrations (expert-labelled training assemblies) for BC; the largest one "
                "initialises maskable_ppo_graph_bc"})
    bc_epochs: int = field(default=10, metadata={"help": "BC epochs"})
    graph_steps: int = field(default=20_000, metadata={"help": "env steps of each graph-extractor RL baseline"})
    mlp_steps: int = field(default=50_000, metadata={"help": "env steps of each MLP RL baseline"})
    curve_points: int = field(default=6, metadata={"help": "held-out evaluations along each learning curve"})
    curve_episodes: int = field(default=200, metadata={"help": "held-out assemblies per learning-curve point"})
    n_envs: int = field(default=16, metadata={"help": "parallel envs of each RL baseline (DummyVecEnv)"})
    search_budget_ms: float = field(default=50.0, metadata={"help": "planning time per episode of every agent "
                                                                     "acting with search [ms]"})
    search_budget_long_ms: float = field(default=1000.0, metadata={
        "help": "a second, generous planning time per episode [ms] (0: not measured)"})
    natural_pool: int = field(default=1500, metadata={"help": "natural-mix training assemblies (generated)"})
    natural_test: int = field(default=300, metadata={"help": "natural-mix held-out assemblies (generated)"})
    natural_steps: int = field(default=40_000, metadata={"help": "env steps of each natural-mix RL run"})
    feasibility_records: int = field(default=2000, metadata={"help": "feasible training records the "
                                                                      "feasibility scorer is fitted on"})
    seed: int = field(default=0, metadata={"help": "seed of the split, the subsets and every model"})
    threads: int = field(default=1, metadata={"help": "torch threads"})
    only: str = field(default="", metadata={"help": "comma list of jobs to compute in this process (see the module "
                                                   "docstring; empty: all)"})
    report_only: bool = field(default=False, metadata={"help": "only write the report from the stored jobs"})
    progress: bool = field(default=False, metadata={"help": "progress bars"})
    long: bool = field(default=False, metadata={"help": "1M env steps for every RL baseline"})
    quick: bool = field(default=False, metadata={"help": "tiny budgets (smoke test)"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = field(default="", metadata={"help": "result files bc_vs_rl_<name>.* (another configuration "
                                                   "committed next to the default one)"})

    def __post_init__(self) -> None:
        if self.long:
            self.graph_steps = self.mlp_steps = 1_000_000
            self.natural_steps = 200_000
            self.curve_points = 12
        if self.quick:
            self.test_assemblies, self.demos, self.bc_epochs = 12, (8, 16), 1
            self.graph_steps = self.mlp_steps = self.natural_steps = 128
            self.curve_points, self.curve_episodes, self.n_envs = 2, 8, 4
            self.natural_pool, self.natural_test, self.feasibility_records = 12, 8, 24
            self.search_budget_ms, self.search_budget_long_ms = 20.0, 100.0
