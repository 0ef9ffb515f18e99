"""Node input features of the assembly graph: the thesis's encodings and the options of the ablations.

The part node input is ``[assembled-flag, part-type, PE(part-id)]`` and the surface node input
``[surface-type, PE(surface-id)]`` (thesis Sec. 4.2), where ``PE`` is the 16-d sinusoidal positional
encoding of Eq. 4.5-4.6 (:func:`sinusoidal_encoding`). :class:`FeatureConfig` says how they are built,
which geometric inputs (not in the thesis; from :mod:`asp_gym.geometry`) are added, and the unit in which
the network reads each length: the graph and the geometry are in metres, and the network's inputs are
``length_m / unit_m`` (defaults: centimetres for the relation and contact values, as the thesis and every
trained model read them, metres for the workspace poses). The ``*_input`` methods apply those units, for
a single graph (:mod:`agents.graph_data`) and for padded batches (:mod:`agents.rl.extractor`) alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import torch
from torch import Tensor

from asp_gym.checks import check_bool, check_float, check_int

__all__ = ["FeatureConfig", "sinusoidal_encoding", "NUM_PART_TYPES", "NUM_SURFACE_TYPES", "PE_MODES", "FEATURE_LEVELS",
           "STATUS_DIM_3D", "AXIS_DIM_3D"]

NUM_PART_TYPES = 3
"""Part-type codes 0..2 (short profile, long profile, angle bracket)."""
NUM_SURFACE_TYPES = 5
"""Surface-type codes 0..4 (see :class:`asp_gym.parts.SurfaceType`)."""
PE_MODES = ("sinusoidal", "none", "random")
"""Choices of :attr:`FeatureConfig.pe_mode`."""
FEATURE_LEVELS = ("flat", "frames3d")
"""Choices of :attr:`FeatureConfig.level`."""
STATUS_DIM_3D = 2
"""Per-state part inputs after the assembled-flag on the 3D level: ``[stable, held]``."""
_POSE_DIM_3D = (4, 9)  # part pose on the 3D level: [radius, x, y, z] [m], then the rotation matrix (row-major)
_SURFACE_POSE_DIM_3D = (3, 3)  # surface pose on the 3D level: outward normal, then the face centre [m]
AXIS_DIM_3D = 3
"""Edge inputs after the relation value on the 3D level: one-hot axis of a parallel pair (x, y, z)."""


@dataclass(frozen=True)
class FeatureConfig:
    """How node input features are built (defaults: the thesis's inputs).

    :param pe_dim: length of the id positional encoding (thesis: 16).
    :param pe_mode: ``"sinusoidal"`` (thesis Eq. 4.5-4.6), ``"none"`` (ids dropped; ablation) or
        ``"random"`` (a fresh uniform [-1, 1] vector per node and sample instead of the encoding; ablation,
        thesis Fig. 5.6a).
    :param permute_parts: number parts by a random permutation instead of the canonical order (the
        positional encodings of part ids are permuted; ablation, thesis Fig. 5.6b). Needs a generator.
    :param permute_surfaces: the same for surface ids.
    :param workspace: append where things are relative to the robot (not in the thesis: the assembly
        graph is invariant to moving the assembly, but reachability and arm collisions are not): each
        part's ``[radius, x, y]`` [m] in the robot base frame to the part input, each surface's outward
        normal ``[nx, ny]`` and face centre ``[x, y]`` [m] in the base frame to the surface input
        (:func:`asp_gym.geometry.part_workspace_m`, :func:`asp_gym.geometry.surface_workspace_m`).
    :param contact: add four surface-surface edge attributes (not in the thesis; invariant to rotating
        the assembly, like the relation value): ``facing``, ``overlap`` and where that overlap lies on
        the first face (:func:`asp_gym.geometry.surface_contact_m`).
    :param relation_unit_m: the unit [m] of the relation value's distances as the network reads them
        (input = distance [m] / unit; the codes 1 and -1 stay). 0.01: centimetres, the thesis's unit and
        that of every checkpoint stored without this field.
    :param workspace_unit_m: the unit [m] of the workspace positions and radii (normals stay unit vectors).
        1.0: metres, as stored checkpoints read them.
    :param contact_unit_m: the unit [m] of the contact lengths (overlap, lo, hi; ``facing`` stays 0/1).
        0.01: centimetres, as stored checkpoints read them.
    :param level: the level of the assemblies the graph describes (:data:`FEATURE_LEVELS`; checkpoints stored
        without this field are ``"flat"``). ``"frames3d"`` (:mod:`agents.graph_data3d`): six surfaces per part;
        the part input gains the part's on-table flag (after the workspace pose) and ends with the state's ``[stable, held]`` flags (after the static inputs); the edge
        input gains the one-hot axis of each parallel pair after the relation value; ``workspace`` adds
        the part's ``[radius, x, y, z]`` [m] and rotation matrix (9) in the robot base frame and each surface's
        outward normal (3) and face centre (3) [m]; ``contact`` adds ``[touching, overlap_a, overlap_b]``: the
        two faces touch, and the overlap of their rectangles along the plane's two axes [m] (parallel faces
        of different parts).
    """

    pe_dim: int = 16
    pe_mode: str = "sinusoidal"
    permute_parts: bool = False
    permute_surfaces: bool = False
    workspace: bool = False
    contact: bool = False
    relation_unit_m: float = 0.01
    workspace_unit_m: float = 1.0
    contact_unit_m: float = 0.01
    level: str = field(default="flat", metadata={"choices": FEATURE_LEVELS})

    def __post_init__(self) -> None:
        if self.pe_mode not in PE_MODES:
            raise ValueError(f"FeatureConfig: pe_mode={self.pe_mode!r} is not one of {PE_MODES}")
        if self.level not in FEATURE_LEVELS:
            raise ValueError(f"FeatureConfig: level={self.level!r} is not one of {FEATURE_LEVELS}")
        check_int("FeatureConfig.pe_dim", self.pe_dim, lo=0, hint="a non-negative even number")
        if self.pe_dim % 2:
            raise ValueError(f"FeatureConfig.pe_dim={self.pe_dim}: must be a non-negative even number")
        for name in ("permute_parts", "permute_surfaces", "workspace", "contact"):
            check_bool(f"FeatureConfig.{name}", getattr(self, name))
        for name in ("relation_unit_m", "workspace_unit_m", "contact_unit_m"):
            check_float(f"FeatureConfig.{name}", getattr(self, name), lo=0.0, lo_open=True,
                        hint="a length in metres (0.01: centimetres)")

    @property
    def id_dim(self) -> int:
        return 0 if self.pe_mode == "none" else self.pe_dim

    @property
    def frames3d(self) -> bool:
        """Whether the graph is the 3D level's (``level == "frames3d"``)."""
        return self.level == "frames3d"

    @property
    def status_dim(self) -> int:
        """Per-state part inputs after the static ones: ``[stable, held]`` on the 3D level, none on the flat."""
        return STATUS_DIM_3D if self.frames3d else 0

    @property
    def part_dim(self) -> int:
        """Part node input size: assembled-flag + part-type + id encoding (+ workspace pose) (3D level: + on-table
        flag + status)."""
        if self.frames3d:  # ... (+ pose) + on-table flag + [stable, held]
            return 2 + self.id_dim + sum(_POSE_DIM_3D) * self.workspace + 1 + self.status_dim
        return 2 + self.id_dim + 3 * self.workspace

    @property
    def surface_dim(self) -> int:
        """Surface node input size: surface-type + id encoding (+ workspace pose)."""
        pose = sum(_SURFACE_POSE_DIM_3D) if self.frames3d else 4
        return 1 + self.id_dim + pose * self.workspace

    @property
    def edge_dim(self) -> int:
        """Surface-surface edge attribute size: relation value (+ axis on the 3D level) (+ contact)."""
        if self.frames3d:
            return 1 + AXIS_DIM_3D + 3 * self.contact
        return 1 + 4 * self.contact

    @property
    def stochastic(self) -> bool:
        """Whether featurisation draws random numbers (random encodings or permutations)."""
        return self.pe_mode == "random" or self.permute_parts or self.permute_surfaces

    def to_dict(self) -> dict:
        return asdict(self)

    def relation_input(self, relation_m: Tensor, surface_part: Tensor) -> Tensor:
        """(..., M, M) relation values as the network reads them: distances [m] / ``relation_unit_m``.

        :param relation_m: (..., M, M) relation matrices (:mod:`asp_gym.graph`; distances [m]; zeros on
            padding, which stay zeros).
        :param surface_part: (..., M) owning part of each surface (tells the same-part code 1 from a 1 m
            distance; the diagonal's 0 and the orthogonal code -1 stay too).
        """
        if self.relation_unit_m == 1.0:
            return relation_m.float()
        same = surface_part.unsqueeze(-1) == surface_part.unsqueeze(-2)
        scaled = _in_unit(relation_m, self.relation_unit_m)
        return torch.where(same | (relation_m < 0), relation_m.float(), scaled)

    def edge_input(self, edge_m: Tensor, surface_part: Tensor) -> Tensor:
        """(..., M, M, E) edge attributes ``[relation(, facing, overlap, lo, hi)]`` in metres as the network
        reads them (:meth:`relation_input`, :meth:`contact_input`; one pass over a whole padded batch)."""
        rel = self.relation_input(edge_m[..., 0], surface_part).unsqueeze(-1)
        if edge_m.shape[-1] == 1:
            return rel
        if self.frames3d:  # [relation, axis one-hot (3)(, touching, overlap_a, overlap_b)]
            axis = edge_m[..., 1:1 + AXIS_DIM_3D].float()
            if edge_m.shape[-1] == 1 + AXIS_DIM_3D:
                return torch.cat([rel, axis], dim=-1)
            return torch.cat([rel, axis, self.contact_input(edge_m[..., 1 + AXIS_DIM_3D:])], dim=-1)
        return torch.cat([rel, self.contact_input(edge_m[..., 1:])], dim=-1)

    def part_workspace_input(self, workspace_m: Tensor) -> Tensor:
        """(..., 3) ``[radius, x, y]`` [m] / ``workspace_unit_m``; on the 3D level (..., 13) ``[radius, x, y,
        z]`` [m] / ``workspace_unit_m`` and the rotation matrix as is."""
        if self.frames3d:
            n = _POSE_DIM_3D[0]
            return torch.cat([_in_unit(workspace_m[..., :n], self.workspace_unit_m), workspace_m[..., n:].float()],
                             dim=-1)
        return _in_unit(workspace_m, self.workspace_unit_m)

    def surface_workspace_input(self, surface_workspace_m: Tensor) -> Tensor:
        """(..., 4) ``[nx, ny, x, y]``: the normal as is, the centre [m] / ``workspace_unit_m``; on the 3D
        level (..., 6) ``[nx, ny, nz, x, y, z]``."""
        t = surface_workspace_m.float()
        if self.workspace_unit_m == 1.0:
            return t
        k = _SURFACE_POSE_DIM_3D[0] if self.frames3d else 2
        return torch.cat([t[..., :k], _in_unit(surface_workspace_m[..., k:], self.workspace_unit_m)], dim=-1)

    def contact_input(self, contact_m: Tensor) -> Tensor:
        """(..., 4) ``[facing, overlap, lo, hi]``: ``facing`` as is, the lengths [m] / ``contact_unit_m``."""
        t = contact_m.float()
        if self.contact_unit_m == 1.0:
            return t
        return torch.cat([t[..., :1], _in_unit(contact_m[..., 1:], self.contact_unit_m)], dim=-1)


def _in_unit(values_m: Tensor, unit_m: float) -> Tensor:
    """float32 ``values_m / unit_m``: the metres snapped to whole micrometres (float32 metres carry noise
    below that), then divided once, so that metres / 0.01 give exactly the float32 centimetres the old
    arrays held (they were rounded to 1e-6 cm); unit 1 passes the values through."""
    if unit_m == 1.0:
        return values_m.float()
    return torch.round(values_m.float() * 1e6) / (1e6 * unit_m)  # whole um (exact in float32 below 16 m) / um per unit


def sinusoidal_encoding(ids: Tensor | Sequence[int], dim: int = 16) -> Tensor:
    """Sinusoidal positional encoding (Vaswani et al., 2017; thesis Eq. 4.5-4.6).

    ``p_t[2k] = sin(w_k t)``, ``p_t[2k+1] = cos(w_k t)`` with ``w_k = 1 / 10000^(2k/d)``.

    :param ids: integer ids t, shape (L,).
    :param dim: encoding length d (even).
    :return: float32 tensor (L, d).
    """
    if dim % 2:
        raise ValueError(f"dim={dim} must be even")
    t = torch.as_tensor(ids, dtype=torch.float64).reshape(-1, 1)
    k = torch.arange(dim // 2, dtype=torch.float64)
    omega = 1.0 / (10000.0 ** (2.0 * k / dim))
    out = torch.empty(t.shape[0], dim, dtype=torch.float64)
    out[:, 0::2] = torch.sin(t * omega)
    out[:, 1::2] = torch.cos(t * omega)
    return out.float()


_PE_CACHE: dict[tuple[int, int], Tensor] = {}


def _pe_table(n: int, dim: int) -> Tensor:
    """Encodings of ids 0..n-1 (cached; rows of a larger table are identical)."""
    size = max(32, 1 << max(0, n - 1).bit_length())
    key = (size, dim)
    tab = _PE_CACHE.get(key)
    if tab is None:
        tab = _PE_CACHE[key] = sinusoidal_encoding(range(size), dim)
    return tab[:n]


def id_features(n: int, cfg: FeatureConfig, perm: Tensor | None, gen: torch.Generator | None) -> Tensor:
    """(n, id_dim) id encodings of nodes 0..n-1 (permuted by ``perm``; random ones drawn from ``gen``)."""
    if cfg.pe_mode == "none":
        return torch.zeros(n, 0)
    if cfg.pe_mode == "random":
        return torch.rand(n, cfg.pe_dim, generator=gen) * 2.0 - 1.0
    tab = _pe_table(n, cfg.pe_dim)
    return tab if perm is None else tab[perm]


def type_features(codes: Tensor) -> Tensor:
    """(L, 1) float32 type codes as the thesis feeds them (the raw code)."""
    return codes.float().unsqueeze(-1)
