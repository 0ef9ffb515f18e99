"""The options of behaviour-cloning training (:class:`TrainConfig`), apart from the training itself
(:mod:`agents.train`) so that turning them into command-line flags imports no PyTorch Geometric."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from asp_gym.checks import check_bool, check_choice, check_float, check_int

__all__ = ["TrainConfig", "LR_SCHEDULES"]

LR_SCHEDULES = ("constant", "one_cycle")
"""Choices of :attr:`TrainConfig.lr_schedule`."""


@dataclass(frozen=True)
class TrainConfig:
    """Behaviour-cloning options (defaults: thesis Table 4.1 where it gives one, except the training budget).

    Budget (issue 23): 4 epochs under a one-cycle schedule peaking at 0.005, where the thesis trains 33 epochs
    at a constant 0.002182 (``epochs=33, lr=0.002182, lr_schedule="constant"``, the defaults until session 12).
    The default planner (head ``"validity"``) does not read the network, so its plans are the learned validity
    model's; the network learns less. On the first 1,200 feasible ``flat-v0`` train assemblies, measured on the
    900 feasible ``flat-v0`` val assemblies (``benchmarks/results/bc_defaults_speed.md``, both budgets in one
    process, load 3.3-4.0): the network trains in 31 s instead of 345 s, its val loss is 0.151 instead of 0.057,
    its own head's top-1 plan replays on 609 of 900 instead of 813 (0.68 against 0.90); the whole ``train_bc``
    call takes 37 CPU s instead of 310 (38 s wall instead of 381). Among the 3-5 epoch budgets screened on val
    (constant rate, one-cycle peaks 0.003-0.01, batches of 64-512 states) this one learned the most. Train
    longer (``TrainConfig.thesis()``, the budget above) when the network's own head, RL initialisation from the policy or
    the feasibility flow matters.

    :param epochs: maximum number of epochs (thesis: 33; default 4, see above).
    :param batch_size: states per batch (thesis: 256); batches are made of whole assemblies.
    :param lr: Adam learning rate (thesis: 0.002182, constant); the peak rate of a ``"one_cycle"`` schedule
        (default 0.005).
    :param lr_schedule: ``"constant"`` (the thesis) or ``"one_cycle"`` (default; Smith and Topping, 2019: the rate
        rises linearly from ``lr / 25`` to ``lr`` over the first 30 percent of the ``epochs`` budget, then falls
        along a cosine to ``lr / 25e4``; set per batch by the fraction of the budget's states seen).
    :param reg_weight: weight delta of the already-placed regulariser (thesis: 0.3).
    :param val_fraction: fraction of assemblies held out for validation (0 disables validation and early
        stopping).
    :param patience: epochs without validation improvement before stopping (None: never stop early); the
        best weights are kept.
    :param seed: seeds weight init, the split, shuffling, dropout and stochastic features.
    :param binary: include infeasible assemblies (initial state, all-zero target; thesis Sec. 5.4.4 (a)).
    :param max_states_per_assembly: optional cap of samples per assembly (subsampled, seeded).
    :param num_threads: torch intra-op threads during training and the validity model's fit (None: leave
        torch's setting). Default 1: on a shared 2-core machine a second thread waits on busy cores (10x
        slower with two: benchmarks/results/profile_training.md); on an idle one two threads train about
        1.35x faster (pass ``num_threads=2``). One thread also makes training reproducible run to run.
    :param progress: show a tqdm progress bar on stderr (of the training states, epoch after epoch; and of
        the learned validity model's fit); False keeps training silent.
    """

    epochs: int = 4
    batch_size: int = 256
    lr: float = 0.005
    lr_schedule: str = field(default="one_cycle", metadata={"choices": LR_SCHEDULES})
    reg_weight: float = 0.3
    val_fraction: float = 0.1
    patience: int | None = 5
    seed: int = 0
    binary: bool = False
    max_states_per_assembly: int | None = None
    num_threads: int | None = 1
    progress: bool = True

    def __post_init__(self) -> None:
        where = "TrainConfig"
        check_int(f"{where}.epochs", self.epochs, lo=1)
        check_int(f"{where}.batch_size", self.batch_size, lo=1)
        check_float(f"{where}.lr", self.lr, lo=0.0, lo_open=True)
        check_choice(f"{where}.lr_schedule", self.lr_schedule, LR_SCHEDULES)
        check_float(f"{where}.reg_weight", self.reg_weight)
        check_float(f"{where}.val_fraction", self.val_fraction, lo=0.0, hi=1.0, hi_open=True)
        check_int(f"{where}.patience", self.patience, lo=1, optional=True)
        check_int(f"{where}.seed", self.seed, lo=0)
        check_bool(f"{where}.binary", self.binary)
        check_int(f"{where}.max_states_per_assembly", self.max_states_per_assembly, lo=1, optional=True)
        check_int(f"{where}.num_threads", self.num_threads, lo=1, optional=True)
        check_bool(f"{where}.progress", self.progress)

    @classmethod
    def thesis(cls, **changes) -> TrainConfig:
        """The thesis's training budget (Table 4.1): 33 epochs at a constant 0.002182, the defaults until
        session 12 (every committed benchmark figure of a network measured before then used it); ``changes``
        replace fields, e.g. ``TrainConfig.thesis(epochs=12, seed=1)``."""
        return cls(**{"epochs": 33, "lr": 0.002182, "lr_schedule": "constant", **changes})

    def to_dict(self) -> dict:
        return asdict(self)
