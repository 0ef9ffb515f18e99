"""The configuration of the Graph Assembly Network (:class:`NetworkConfig`) and its named variants
(:func:`network_config`), apart from the network itself (:mod:`agents.model`) so that reading, checking or
turning it into command-line flags imports no PyTorch Geometric."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from agents.features import FeatureConfig
from agents.size_guard import check_model_size, network_size
from asp_gym.checks import check_bool, check_float, check_int
from asp_gym.overrides import with_changes

__all__ = ["NetworkConfig", "network_config", "VARIANTS", "NORMS"]

VARIANTS = ("thesis", "relational")
"""Named network configurations of :func:`network_config`."""
NORMS = ("instance", "layer", "none")
"""Choices of :attr:`NetworkConfig.norm`."""


@dataclass(frozen=True)
class NetworkConfig:
    """Architecture of the Graph Assembly Network (defaults: the thesis's network, Table 4.1).

    :param hidden_channels: width of every block (94).
    :param surface_blocks: number of surface blocks (3).
    :param part_blocks: number of part blocks (1).
    :param negative_slope: LeakyReLU slope inside the GATv2 attention (0.15).
    :param dropout: dropout probability on the attention coefficients (0.02).
    :param heads: attention heads per block (1); heads are averaged, so the width stays ``hidden_channels``.
    :param norm_affine: learned scale and shift in the norms (thesis Eq. 4.7: yes).
    :param norm: the norm of every block: ``"instance"`` (thesis: per graph and channel over the graph's
        nodes), ``"layer"`` (per node over channels) or ``"none"``.
    :param state_blocks: how many of the last surface blocks also take the owning part's assembled-flag
        as an input channel (thesis: 0, the surfaces never see the state).
    :param relation_layers: relational attention layers over the complete part graph after the part
        blocks, with the assembled-flags as inputs (thesis: 0; ``"relational"``: 3).
    :param relation_heads: attention heads of those layers (each of width ``hidden_channels // heads``).
    :param pair_channels: size of the learned part-pair edge features of those layers.
    :param features: node input construction (:class:`~agents.features.FeatureConfig`).
    """

    hidden_channels: int = 94
    surface_blocks: int = 3
    part_blocks: int = 1
    negative_slope: float = 0.15
    dropout: float = 0.02
    heads: int = 1
    norm_affine: bool = True
    norm: str = field(default="instance", metadata={"choices": NORMS})
    state_blocks: int = 0
    relation_layers: int = 0
    relation_heads: int = 4
    pair_channels: int = 32
    features: FeatureConfig = field(default_factory=FeatureConfig)

    def __post_init__(self) -> None:
        where = "NetworkConfig"
        if self.norm not in NORMS:
            raise ValueError(f"{where}: norm={self.norm!r} is not one of {NORMS}")
        for name in ("surface_blocks", "part_blocks", "hidden_channels", "heads", "pair_channels"):
            check_int(f"{where}.{name}", getattr(self, name), lo=1)
        check_float(f"{where}.negative_slope", self.negative_slope)
        check_float(f"{where}.dropout", self.dropout, lo=0.0, hi=1.0)
        check_bool(f"{where}.norm_affine", self.norm_affine)
        if isinstance(self.features, dict):
            object.__setattr__(self, "features", FeatureConfig(**self.features))
        if not isinstance(self.features, FeatureConfig):
            raise ValueError(f"{where}.features={self.features!r}: must be a FeatureConfig (or a dict of its fields)")
        check_int(f"{where}.state_blocks", self.state_blocks, lo=0, hi=self.surface_blocks,
                  hint="at most surface_blocks")
        check_int(f"{where}.relation_layers", self.relation_layers, lo=0)
        check_int(f"{where}.relation_heads", self.relation_heads, lo=1,
                  hi=self.hidden_channels if self.relation_layers else None, hint="at most hidden_channels")
        check_model_size(f"{where}(hidden_channels={self.hidden_channels}, surface_blocks={self.surface_blocks}, "
                         f"relation_layers={self.relation_layers})", network_size(self),
                         "hidden_channels, heads, pair_channels or the number of blocks and layers")

    @property
    def variant(self) -> str:
        """``"thesis"`` or ``"relational"`` when this is exactly that named configuration, else ``"custom"``."""
        for name in VARIANTS:
            level = {} if self.features.level == "flat" else {"features": {"level": self.features.level}}
            if self == network_config(name, **level):
                return name
        return "custom"

    def to_dict(self) -> dict:
        d = asdict(self)
        d["features"] = self.features.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> NetworkConfig:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        feats = dict(d.pop("features", {}) or {})
        for key, neutral in (("type_encoding", "scalar"), ("relation_scale", 1.0)):
            if key in feats:
                if feats.pop(key) != neutral:
                    raise ValueError(f"a stored config uses the removed feature option {key!r}")
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown NetworkConfig field(s) {sorted(unknown)}")
        fknown = {f.name for f in fields(FeatureConfig)}
        if set(feats) - fknown:
            raise ValueError(f"unknown FeatureConfig field(s) {sorted(set(feats) - fknown)}")
        return cls(**d, features=FeatureConfig(**feats))


def network_config(variant: str = "relational", **changes) -> NetworkConfig:
    """A named network configuration, with optional field changes.

    * ``"thesis"``: the thesis's Graph Assembly Network (Table 4.1; 51,701 parameters), thesis inputs.
    * ``"relational"`` (the default, measured best): the thesis's blocks, then 3 relational attention
      layers over the part graph that see which parts are placed (see the module docstring), and the
      geometric inputs (``FeatureConfig(contact=True, workspace=True)``; 203,309 parameters).

    :param variant: one of :data:`VARIANTS`.
    :param changes: :class:`NetworkConfig` fields to replace (:func:`asp_gym.with_changes`); ``features``
        takes a :class:`~agents.features.FeatureConfig` or a dict of changes of the variant's.
    :raises ValueError: for an unknown variant or an unknown change.
    """
    if variant == "thesis":
        base = NetworkConfig()
    elif variant == "relational":
        base = NetworkConfig(relation_layers=3, features=FeatureConfig(contact=True, workspace=True))
    else:
        raise ValueError(f"unknown network variant {variant!r}; choose one of {VARIANTS}")
    return with_changes(base, changes, where="network_config")
