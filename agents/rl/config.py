"""Configuration of the RL baselines: one dataclass for the API, the CLI and the benchmark."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace

from asp_gym.checks import check_bool, check_choice, check_float, check_int

__all__ = ["RLConfig", "ALGOS", "EXTRACTORS", "VEC_ENVS", "RL_NETWORKS", "MAX_STEPS", "MAX_ENVS", "GRAPH_PPO_BATCH",
           "GRAPH_PPO_EPOCHS", "GRAPH_MASKABLE_PPO_EPOCHS", "GRAPH_PPO_ENVS", "GRAPH_PPO_ROLLOUT", "BATCH", "EPOCHS", "ENVS", "STEPS"]

ALGOS = ("maskable_ppo", "ppo", "dqn")
"""RL algorithms: sb3-contrib ``MaskablePPO`` (uses the env's action mask), SB3 ``PPO`` and ``DQN`` (no
mask: an invalid action ends the episode with the failure reward, as for any unmasked agent)."""
EXTRACTORS = ("graph", "mlp")
"""Observation encoders: ``"graph"`` (the Graph Assembly Network trunk with per-part heads,
:class:`~agents.rl.extractor.GraphFeaturesExtractor`) or ``"mlp"`` (SB3's ``MultiInputPolicy``: an MLP
over the flattened observation)."""
VEC_ENVS = ("dummy", "subproc")
"""Vector envs: SB3 ``DummyVecEnv`` (all envs in this process) or ``SubprocVecEnv`` (one process per env,
``spawn`` start method)."""
RL_NETWORKS = ("compact", "small", "relational", "thesis")
"""Graph networks of :class:`RLConfig` ``network``: ``"compact"`` is the relational network at a width and
depth RL can afford on a CPU (:func:`agents.rl.rl_network_config`); the others are
:func:`agents.network_config`'s variants."""

MAX_STEPS = 10_000_000
"""Upper bound of the step counts of :class:`RLConfig` (``n_steps``, ``batch_size``, ``n_epochs``,
``buffer_size``): beyond what a run of this code trains (200k steps by default); the memory of the
buffers these allocate is checked exactly before training (:func:`agents.size_guard.check_rl_buffers`)."""
GRAPH_PPO_BATCH = 512
"""Default PPO / MaskablePPO minibatch with the graph extractor: large enough that the extractor runs the
network once per assembly size (:func:`agents.rl.extractor.embed_by_size`)."""
GRAPH_PPO_EPOCHS = 3
"""Default PPO epochs per rollout with the graph extractor (5 before issue 23's second change: see
:class:`RLConfig`)."""
GRAPH_MASKABLE_PPO_EPOCHS = 2
"""Default MaskablePPO epochs per rollout with the graph extractor (3 before issue 23's third change: 2 learned as
much at 500k env steps on ``flat-v0``'s val split, with a third less of the update's work; see :class:`RLConfig`).
PPO without the mask keeps :data:`GRAPH_PPO_EPOCHS` (not measured with 2)."""
GRAPH_PPO_ENVS = 32
"""Default in-process envs of PPO / MaskablePPO with the graph extractor: a rollout step runs the network on
twice the states of :data:`ENVS` for about the same number of calls (16 before issue 23's second change)."""
GRAPH_PPO_ROLLOUT = 1024
"""Default env steps per rollout of PPO / MaskablePPO with the graph extractor and in-process envs: ``n_steps``
is this divided by ``n_envs`` (32 x 32 by default; 16 envs get the 64 steps they had before issue 23's second
change)."""
ENVS = 16
"""Default in-process envs otherwise (``vec_env="dummy"``)."""
STEPS = 64
"""Default PPO steps per env per rollout otherwise."""
BATCH = 128
"""Default DQN batch, and PPO minibatch with the MLP extractor."""
EPOCHS = 10
"""Default PPO epochs per rollout with the MLP extractor."""
MAX_ENVS = 4096
"""Upper bound of :attr:`RLConfig.n_envs` (each env holds its own simulator)."""


@dataclass(frozen=True)
class RLConfig:
    """Options of :func:`agents.train_rl` (defaults: the best configuration measured with MaskablePPO and the
    graph extractor -- 10 epochs of 128-state minibatches at learning rate 1e-3 learned more per env step
    than 4 epochs of 256 at 3e-4; 5 epochs of 512-state minibatches (a default of issue 23) learn
    less over the first 20k env steps -- held-out success 0.685 / 0.76 at 10k / 20k against 0.785 /
    0.845 -- and as much from 30k on (0.81 both at 30k; 0.86 / 0.87 / 0.875 against 0.85 / 0.855 / 0.84
    at 40k / 50k / 60k; 0.905 at 100k), at 2.7-2.9x the env steps per second
    (``benchmarks/results/profile_rl*``); issue 23's second change, 32 envs x 32 steps and 3 epochs instead of
    16 x 64 and 5, learned as much over 100k env steps on ``flat-v0``'s val split (0.86 against 0.855 at 100k,
    one seed, 200 assemblies; ``benchmarks/results/rl_schedule_curves*``) and at 500k env steps 94.8% greedy on
    ``bc_vs_rl``'s 501 held-out assemblies against 93.2% (``benchmarks/results/bc_vs_rl_long_h1_final``,
    ``bc_vs_rl_long``), at 1.6x the env steps per CPU second; issue 23's third change, 2 MaskablePPO epochs instead of 3,
    learned as much over 500k env steps on the val split (0.930 / 0.905 against 0.940 / 0.915 at 500k, seeds 0 / 1;
    0.917 against 0.915 over the last three points; ``benchmarks/results/rl_schedule_curves_epochs``) -- and SB3's own
    defaults where nothing was varied).

    :param total_timesteps: training budget [env steps, summed over the vector envs].
    :param n_envs: parallel envs (None: with ``vec_env="dummy"``, :data:`GRAPH_PPO_ENVS` for PPO and
        MaskablePPO with the graph extractor, :data:`ENVS` otherwise; one per available CPU with ``"subproc"``).
    :param vec_env: ``"dummy"`` (every env in this process; the env steps in ~20 us, so batching the
        network over many envs pays more than processes) or ``"subproc"`` (``SubprocVecEnv``, spawn).
    :param seed: seeds the networks, the algorithm and the envs (env i starts from ``seed + i``).
    :param extractor: ``"graph"`` or ``"mlp"`` (see :data:`EXTRACTORS`).
    :param network: graph network from scratch (see :data:`RL_NETWORKS`; ``init_from`` uses the BC
        checkpoint's network instead).
    :param learning_rate: Adam learning rate.
    :param gamma: discount (episodes last at most ``max_parts`` steps and reward only the end).
    :param n_steps: PPO: steps per env per rollout (None: :data:`GRAPH_PPO_ROLLOUT` / ``n_envs`` for PPO and
        MaskablePPO with the graph extractor and ``vec_env="dummy"``, :data:`STEPS` otherwise).
    :param batch_size: PPO minibatch / DQN batch size (>= 2: SB3's PPO needs 2; None:
        :data:`GRAPH_PPO_BATCH` for PPO and MaskablePPO with the graph extractor, :data:`BATCH` otherwise).
    :param n_epochs: PPO epochs per rollout (None: :data:`GRAPH_MASKABLE_PPO_EPOCHS` for MaskablePPO and
        :data:`GRAPH_PPO_EPOCHS` for PPO with the graph extractor,
        :data:`EPOCHS` with the MLP).
    :param gae_lambda: PPO GAE lambda.
    :param clip_range: PPO clip range.
    :param ent_coef: PPO entropy bonus.
    :param minibatch_episodes: PPO: build minibatches from runs of consecutive steps of one env (whole
        episodes, mostly), so that states of one assembly share the graph network's state-independent
        layers (False: SB3's uniform shuffle).
    :param buffer_size: DQN replay buffer size [transitions] (a graph observation is ~16 kB, stored twice).
    :param learning_starts: DQN: steps before learning starts.
    :param train_freq: DQN: env steps (per env) between updates.
    :param target_update_interval: DQN: env steps between target network updates.
    :param exploration_fraction: DQN: fraction of the budget over which epsilon decays.
    :param exploration_final_eps: DQN: final epsilon.
    :param workspace_features: give the MLP policy ``part_workspace`` (the part positions relative to the
        robot; the graph extractor takes what its network needs).
    :param eval_every: evaluate on the held-out assemblies every this many env steps (0: only at the end).
    :param eval_episodes: held-out assemblies per evaluation (None: all).
    :param tensorboard_log: TensorBoard log directory (None: no logs).
    :param progress: show a progress bar (on stderr).
    :param num_threads: torch intra-op threads during training (None: leave torch's setting).
    """

    total_timesteps: int = 200_000
    n_envs: int | None = None
    vec_env: str = field(default="dummy", metadata={"choices": VEC_ENVS})
    seed: int = 0
    extractor: str = field(default="graph", metadata={"choices": EXTRACTORS})
    network: str = field(default="compact", metadata={"choices": RL_NETWORKS})
    learning_rate: float = 1e-3
    gamma: float = 1.0
    n_steps: int | None = None
    batch_size: int | None = None
    n_epochs: int | None = None
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.01
    minibatch_episodes: bool = True
    buffer_size: int = 20_000
    learning_starts: int = 1_000
    train_freq: int = 4
    target_update_interval: int = 2_000
    exploration_fraction: float = 0.3
    exploration_final_eps: float = 0.02
    workspace_features: bool = True
    eval_every: int = 10_000
    eval_episodes: int | None = 500
    tensorboard_log: str | None = None
    progress: bool = True
    num_threads: int | None = 1

    def __post_init__(self) -> None:
        where = "RLConfig"
        check_int(f"{where}.total_timesteps", self.total_timesteps, lo=1)
        check_int(f"{where}.n_envs", self.n_envs, lo=1, hi=MAX_ENVS, optional=True)
        for name, choices in (("vec_env", VEC_ENVS), ("extractor", EXTRACTORS), ("network", RL_NETWORKS)):
            check_choice(f"{where}.{name}", getattr(self, name), choices)
        check_int(f"{where}.seed", self.seed, lo=0)
        for name, hi in (("n_steps", MAX_STEPS), ("batch_size", MAX_STEPS), ("n_epochs", MAX_STEPS),
                         ("buffer_size", MAX_STEPS), ("train_freq", None), ("target_update_interval", None)):
            check_int(f"{where}.{name}", getattr(self, name), lo=2 if name == "batch_size" else 1, hi=hi,
                      optional=name in ("batch_size", "n_epochs", "n_steps"))
        check_float(f"{where}.learning_rate", self.learning_rate, lo=0.0, lo_open=True)
        for name in ("gamma", "gae_lambda", "exploration_fraction", "exploration_final_eps"):
            check_float(f"{where}.{name}", getattr(self, name), lo=0.0, hi=1.0)
        check_float(f"{where}.clip_range", self.clip_range, lo=0.0, lo_open=True)
        check_float(f"{where}.ent_coef", self.ent_coef)
        check_int(f"{where}.eval_every", self.eval_every, lo=0)
        check_int(f"{where}.learning_starts", self.learning_starts, lo=0)
        check_int(f"{where}.eval_episodes", self.eval_episodes, lo=1, optional=True, hint="None for all")
        check_int(f"{where}.num_threads", self.num_threads, lo=1, optional=True)
        for name in ("minibatch_episodes", "workspace_features", "progress"):
            check_bool(f"{where}.{name}", getattr(self, name))
        if self.tensorboard_log is not None and not isinstance(self.tensorboard_log, str):
            raise ValueError(f"{where}.tensorboard_log={self.tensorboard_log!r}: must be a directory path (a "
                             "string) or None")

    def resolved(self, algo: str, cpus: int = 1) -> RLConfig:
        """This config with ``batch_size``, ``n_epochs``, ``n_steps`` and ``n_envs`` set for ``algo`` where they
        are None (``cpus``: the envs of ``vec_env="subproc"``)."""
        graph_ppo = self.extractor == "graph" and algo != "dqn"
        batch = self.batch_size or (GRAPH_PPO_BATCH if graph_ppo else BATCH)
        graph_epochs = GRAPH_MASKABLE_PPO_EPOCHS if algo == "maskable_ppo" else GRAPH_PPO_EPOCHS
        epochs = self.n_epochs or (graph_epochs if self.extractor == "graph" else EPOCHS)
        dummy = self.vec_env == "dummy"
        envs = self.n_envs or ((GRAPH_PPO_ENVS if graph_ppo else ENVS) if dummy else max(1, cpus))
        steps = self.n_steps or (max(1, GRAPH_PPO_ROLLOUT // envs) if graph_ppo and dummy else STEPS)
        return replace(self, batch_size=batch, n_epochs=epochs, n_steps=steps, n_envs=envs)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> RLConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown RLConfig field(s) {sorted(unknown)}")
        return cls(**d)
