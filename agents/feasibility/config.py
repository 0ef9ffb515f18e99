"""Configuration of the feasibility scorers, shared by the API, the CLI and the benchmark:
:class:`FeasibilityConfig`, with the method-specific options nested (:class:`FlowConfig`,
:class:`OCSVMConfig`, :class:`SetSizeConfig`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from agents.size_guard import check_model_size, flow_size
from agents.validity_model import ValidityModelConfig
from asp_gym.checks import check_bool, check_choice, check_float, check_int

__all__ = ["METHODS", "VECTOR_KINDS", "THRESHOLD_RULES", "FlowConfig", "OCSVMConfig", "SetSizeConfig",
           "FeasibilityConfig"]

METHODS = ("validity", "flow", "ocsvm", "set_size", "joint")
"""Scoring methods (:func:`agents.fit_feasibility`):

* ``"validity"``: the learned validity model of the level (flat, or :mod:`agents.validity_model3d` on
  frames3d) fitted on feasible assemblies; the score is the best sequence score of the planner's search over
  its predicted probabilities (not in the thesis; measured best on both levels);
* ``"flow"``: a RealNVP normalizing flow (nflows) on a per-assembly vector; score = log-likelihood
  (thesis Sec. 4.5.1);
* ``"ocsvm"``: a one-class SVM (RBF kernel) on the same vector (thesis Sec. 5.4.1);
* ``"set_size"``: the Graph Assembly Network's planner: the assembly is feasible when some planned sequence
  passes the threshold, so the score is the best sequence score (thesis Sec. 4.5.2);
  ``set_size={"binary": True}`` trains the network on infeasible initial states too (all-zero target);
* ``"joint"``: ``"set_size"`` and ``"flow"`` on the same network: each score standardised by the median and
  interquartile range of its values on the feasible training records (the best sequence score as a logit),
  and the smaller of the two kept (an assembly must look feasible to both; not in the thesis; the best of
  the network's scorers on frames3d, where the planner misses blocked orders that the flow's latent density
  catches)."""

VECTOR_KINDS = ("latent", "validity")
"""What the flow and the one-class SVM model: ``"latent"``, the channel-wise mean of the Graph Assembly
Network's part embeddings on the initial-state graph (thesis Sec. 4.5.1); ``"validity"``, what the learned
validity model predicts about the assembly's parts (see :func:`agents.feasibility.inputs.validity_summary`)."""

THRESHOLD_RULES = ("quantile", "mixed")
"""How the decision threshold is chosen: ``"quantile"`` needs no infeasible example (the
``1 - keep_rate`` quantile of held-out feasible scores, so that about ``keep_rate`` of feasible assemblies
are kept); ``"mixed"`` is the thesis's selection on a validation set of both classes (the threshold with the
best balanced accuracy, and for the flow the epoch with the best ROC AUC)."""


@dataclass(frozen=True)
class FlowConfig:
    """The RealNVP flow (affine coupling layers from nflows, learned diagonal Gaussian base) and its training.

    The thesis used 749 coupling layers with 94 hidden channels (16.8M parameters, Table 4.2); on these
    inputs a few layers fit as well (benchmarks/README.md, feasibility), so the default is small.

    :param num_layers: affine coupling layers (alternating masks, a fixed random permutation between).
    :param hidden: hidden channels of each layer's shift-and-scale residual network.
    :param blocks: residual blocks of each shift-and-scale network.
    :param epochs: maximum passes over the training vectors (Adam); the best epoch on the validation set
        is kept (held-out log-likelihood, or ROC AUC with the ``"mixed"`` rule).
    :param lr: Adam learning rate.
    :param weight_decay: Adam weight decay.
    :param batch_size: vectors per step.
    :param noise_std: standard deviation of the Gaussian noise added to the standardized training vectors
        (keeps the density from collapsing onto the low-dimensional set that tanh latents lie on).
    :param patience: epochs without validation improvement before stopping.
    """

    num_layers: int = 6
    hidden: int = 64
    blocks: int = 2
    epochs: int = 300
    lr: float = 1e-3
    weight_decay: float = 1e-5
    batch_size: int = 128
    noise_std: float = 0.05
    patience: int = 30

    def __post_init__(self) -> None:
        where = "FlowConfig"
        for name in ("num_layers", "hidden", "blocks", "epochs", "batch_size", "patience"):
            check_int(f"{where}.{name}", getattr(self, name), lo=1)
        check_float(f"{where}.lr", self.lr, lo=0.0, lo_open=True)
        check_float(f"{where}.weight_decay", self.weight_decay, lo=0.0)
        check_float(f"{where}.noise_std", self.noise_std, lo=0.0)
        # a lower bound (the smallest input, 1 feature) that needs no data: refused before any fitting;
        # DensityFlow checks the exact size on its real input dimension
        check_model_size(f"{where}(num_layers={self.num_layers}, hidden={self.hidden}, blocks={self.blocks})",
                         flow_size(1, self), "num_layers, hidden or blocks")


@dataclass(frozen=True)
class OCSVMConfig:
    """The one-class SVM (scikit-learn's RBF ``OneClassSVM``, ``gamma="scale"``, on standardized vectors).

    :param nu: upper bound on the share of training vectors left outside the learned region (and lower
        bound on the share of support vectors), in (0, 1].
    """

    nu: float = 0.1

    def __post_init__(self) -> None:
        check_float("OCSVMConfig.nu", self.nu, lo=0.0, hi=1.0, lo_open=True)


@dataclass(frozen=True)
class SetSizeConfig:
    """The set-size planner's own options (the network it plans with is ``FeasibilityConfig.network``).

    :param binary: train the network on infeasible initial states too (all-zero target; the thesis's
        binary-class baseline, Sec. 5.4.4 (a)); needs infeasible records.
    :param final_stability: ``"frames3d"`` only: score 0 when the finished frame does not stand by itself
        (the level's analytic stability rule, :mod:`asp_gym.stability`, applied to the full state: a fact
        given, not learned; the network's state inputs come from the same rule, but it is never shown the
        finished frame). Not in the thesis; read by ``method="set_size"`` and ``"joint"`` only.
    """

    binary: bool = False
    final_stability: bool = False

    def __post_init__(self) -> None:
        check_bool("SetSizeConfig.binary", self.binary)
        check_bool("SetSizeConfig.final_stability", self.final_stability)


_NESTED = {"flow": FlowConfig, "ocsvm": OCSVMConfig, "set_size": SetSizeConfig,
           "validity_model": ValidityModelConfig}
"""The nested configurations of :class:`FeasibilityConfig`, by field."""


@dataclass(frozen=True)
class FeasibilityConfig:
    """Which scorer, what it models, how its threshold is set, and the models it trains when no policy is
    given. Defaults: the best measured (benchmarks/results/feasibility.json).

    Every method reads ``method``, the threshold options (``threshold_rule``, ``keep_rate``,
    ``val_fraction``) and ``num_threads``. The components are trained only for the methods that need them
    (:attr:`uses_network`, :attr:`uses_validity_model`) and only when no policy provides them: the
    network (``network``, ``bc_epochs``) and the learned validity model (``validity_model``). The
    method-specific options are nested: ``flow`` (FlowConfig), ``ocsvm`` (OCSVMConfig) and ``set_size``
    (SetSizeConfig); each method reads only its own.

    :param method: the scorer: validity (learned validity model + search), flow (RealNVP log-likelihood),
        ocsvm (one-class SVM) or set_size (the network's best sequence score).
    :param vectors: the per-assembly vectors flow and ocsvm model: latent (the network's pooled part
        embeddings) or validity (the validity model's predictions per assembly).
    :param network: network variant trained for the latent vectors and for set_size when no policy is given.
    :param bc_epochs: epochs of that network's behaviour cloning.
    :param threshold_rule: quantile (from feasible records only: keep about keep_rate of them) or mixed
        (the thesis: best balanced accuracy on validation records of both classes).
    :param keep_rate: quantile rule: the target share of feasible assemblies kept.
    :param val_fraction: share of the feasible records (and, for the mixed rule, of the infeasible ones)
        held out to choose the threshold and the flow's epoch.
    :param flow: flow only: the flow's architecture and training (FlowConfig).
    :param ocsvm: ocsvm only: the one-class SVM (OCSVMConfig).
    :param set_size: set_size only: its options (SetSizeConfig).
    :param validity_model: the learned validity model fitted when no policy provides one
        (ValidityModelConfig).
    :param num_threads: torch threads while fitting (None: leave torch's setting).
    """

    method: str = field(default="validity", metadata={"choices": METHODS})
    vectors: str = field(default="validity", metadata={"choices": VECTOR_KINDS})
    network: str = field(default="relational", metadata={"choices": ("relational", "thesis")})
    bc_epochs: int = 15
    threshold_rule: str = field(default="quantile", metadata={"choices": THRESHOLD_RULES})
    keep_rate: float = 0.99
    val_fraction: float = 0.2
    flow: FlowConfig = field(default_factory=FlowConfig)
    ocsvm: OCSVMConfig = field(default_factory=OCSVMConfig)
    set_size: SetSizeConfig = field(default_factory=SetSizeConfig)
    validity_model: ValidityModelConfig = field(default_factory=ValidityModelConfig)
    num_threads: int | None = None

    def __post_init__(self) -> None:
        where = "FeasibilityConfig"
        for name, choices in (("method", METHODS), ("vectors", VECTOR_KINDS), ("network", ("relational", "thesis")),
                              ("threshold_rule", THRESHOLD_RULES)):
            check_choice(f"{where}.{name}", getattr(self, name), choices)
        check_float(f"{where}.keep_rate", self.keep_rate, lo=0.0, hi=1.0, lo_open=True, hi_open=True, hint="e.g. 0.99")
        check_float(f"{where}.val_fraction", self.val_fraction, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        check_int(f"{where}.bc_epochs", self.bc_epochs, lo=1)
        check_int(f"{where}.num_threads", self.num_threads, lo=1, optional=True)
        for name, sub in _NESTED.items():
            value = getattr(self, name)
            if isinstance(value, dict):
                object.__setattr__(self, name, sub(**value))
            elif not isinstance(value, sub):
                raise ValueError(f"{where}.{name}={value!r}: must be a {sub.__name__} (or a dict of its fields)")
        if self.set_size.binary and self.method != "set_size":
            raise ValueError(f"{where}: set_size.binary=True applies to method='set_size' only (got "
                             f"{self.method!r})")

    @property
    def uses_network(self) -> bool:
        """Whether this scorer needs a Graph Assembly Network (the latent or the set-size planner)."""
        return self.method in ("set_size", "joint") or (self.method in ("flow", "ocsvm") and self.vectors == "latent")

    @property
    def uses_validity_model(self) -> bool:
        """Whether this scorer needs a learned validity model."""
        return self.method == "validity" or (self.method in ("flow", "ocsvm", "joint") and self.vectors == "validity")

    @property
    def name(self) -> str:
        """A short variant name, e.g. ``"flow[latent, thesis]"`` or ``"set_size[binary, thesis]"``."""
        if self.method in ("flow", "ocsvm"):
            return f"{self.method}[{self.vectors}" + (f", {self.network}]" if self.vectors == "latent" else "]")
        stands = ", final stability" if self.set_size.final_stability else ""
        if self.method == "joint":
            return f"joint[{self.vectors}, {self.network}{stands}]"
        if self.method == "set_size":
            return f"set_size[{'binary' if self.set_size.binary else 'single'}, {self.network}{stands}]"
        return "validity"

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> FeasibilityConfig:
        """Inverse of :meth:`to_dict` (fields it does not know are left out)."""
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        for name, sub in _NESTED.items():
            if isinstance(known.get(name), dict):
                known[name] = sub(**{k: v for k, v in known[name].items() if k in sub.__dataclass_fields__})
        return cls(**known)
