"""The 24 axis-aligned orientations a part may take on the 3D level.

An orientation is a rotation in 90-degree steps about the world axes. It is written as quarter turns
``(rx, ry, rz)``, each in 0..3, applied about world x first, then y, then z::

    R = R_z(rz * 90 deg) @ R_y(ry * 90 deg) @ R_x(rx * 90 deg)

Different triples can give the same rotation (there are 64 triples and 24 rotations); every
:class:`Orientation` keeps its rotation matrix and reports the canonical triple, the lexicographically
smallest one that gives it, so equal rotations compare, hash and serialise equal.

>>> from asp_gym.orientation import Orientation
>>> Orientation.from_quarter_turns(0, 1, 0).apply((1, 0, 0))   # a profile stood up: local x -> world -z
(0, 0, -1)
>>> Orientation.from_quarter_turns(2, 2, 2) == Orientation.identity()
True
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import numpy as np

__all__ = ["Orientation", "ORIENTATIONS", "AXIS_NAMES"]

AXIS_NAMES = ("x", "y", "z")

_Matrix = tuple[tuple[int, int, int], tuple[int, int, int], tuple[int, int, int]]


def _rot(axis: int, quarter_turns: int) -> np.ndarray:
    c, s = ((1, 0), (0, 1), (-1, 0), (0, -1))[quarter_turns % 4]
    m = np.eye(3, dtype=np.int64)
    i, j = (axis + 1) % 3, (axis + 2) % 3  # right-handed: x -> (y, z), y -> (z, x), z -> (x, y)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def _matrix_of(rx: int, ry: int, rz: int) -> _Matrix:
    m = _rot(2, rz) @ _rot(1, ry) @ _rot(0, rx)
    return tuple(tuple(int(v) for v in row) for row in m)  # type: ignore[return-value]


@functools.cache
def _canonical_turns() -> dict[_Matrix, tuple[int, int, int]]:
    out: dict[_Matrix, tuple[int, int, int]] = {}
    for t in itertools.product(range(4), repeat=3):
        out.setdefault(_matrix_of(*t), t)  # product() is lexicographic: the first triple is the smallest
    return out


@dataclass(frozen=True)
class Orientation:
    """One axis-aligned rotation (a signed permutation matrix with determinant +1).

    :param rows: the rotation matrix, as a tuple of three integer rows (use :meth:`from_quarter_turns`).
    :raises ValueError: for a matrix that is not one of the 24 rotations.
    """

    rows: _Matrix

    def __post_init__(self) -> None:
        if self.rows not in _canonical_turns():
            raise ValueError(f"orientation: {self.rows!r} is not an axis-aligned rotation")

    @classmethod
    def from_quarter_turns(cls, rx: int = 0, ry: int = 0, rz: int = 0) -> Orientation:
        """The rotation ``R_z(rz) R_y(ry) R_x(rx)`` in quarter turns (any integers; taken modulo 4)."""
        return cls(_matrix_of(int(rx) % 4, int(ry) % 4, int(rz) % 4))

    @classmethod
    def identity(cls) -> Orientation:
        return cls(_matrix_of(0, 0, 0))

    @property
    def quarter_turns(self) -> tuple[int, int, int]:
        """The canonical ``(rx, ry, rz)``: the lexicographically smallest triple giving this rotation."""
        return _canonical_turns()[self.rows]

    @property
    def matrix(self) -> np.ndarray:
        """The rotation matrix (3, 3), int64 (a fresh array)."""
        return np.array(self.rows, dtype=np.int64)

    def apply(self, v) -> tuple:
        """The rotated vector ``R @ v`` (integers stay integers)."""
        return tuple(sum(self.rows[i][k] * v[k] for k in range(3)) for i in range(3))

    def world_axis(self, local_axis: int) -> tuple[int, int]:
        """``(world axis index, sign)`` that local axis ``local_axis`` (0 x, 1 y, 2 z) points along."""
        for i in range(3):
            if self.rows[i][local_axis]:
                return i, self.rows[i][local_axis]
        raise AssertionError("unreachable: a rotation maps every axis")

    def compose(self, other: Orientation) -> Orientation:
        """The rotation ``self @ other`` (``other`` first)."""
        m = np.array(self.rows) @ np.array(other.rows)
        return Orientation(tuple(tuple(int(v) for v in row) for row in m))  # type: ignore[arg-type]

    @property
    def is_yaw(self) -> bool:
        """True for a rotation about the vertical axis only (the orientations of the flat level)."""
        return self.rows[2] == (0, 0, 1)

    def __repr__(self) -> str:
        return f"Orientation.from_quarter_turns{self.quarter_turns}"


ORIENTATIONS: tuple[Orientation, ...] = tuple(
    sorted((Orientation(m) for m in _canonical_turns()), key=lambda o: o.quarter_turns))
"""All 24 orientations, ordered by their canonical quarter turns."""
