"""The MuJoCo settle test of the 3D level: drop a placed set under gravity and see which parts move.

It validates the analytic stability rule (``asp_gym.stability``) in the tests and in
``benchmarks/stability_settle.py``; the planner never calls it (it costs milliseconds per state, the rule
microseconds). One model is compiled per (assembly, placed set, held set):

* every placed part that is not held is a free body whose geoms are its collision boxes
  (``Part3D.collision_boxes_mm``: one box for a profile or a post, two for the angle bracket's L), at their
  exact sizes; its mass is ``Part3D.mass_kg`` at ``Part3D.com_mm`` with the inertia of its boxes (uniform
  density) about that point;
* every held part is a static body (welded to the world: the second gripper or clamp holds it);
* a weld equality joins each placed bracket to every placed part it touches (``Assembly3D.touching``): a
  bracket bolts the parts it touches; contacts inside a welded pair are excluded, since the weld carries
  that load. A weld between two held parts is left out (both are already fixed);
* the table is a static box whose top is z = 0; gravity -9.81 m/s^2 along z;
* friction of aluminium on aluminium, static, clean and dry: 1.05 (the lower end of the 1.05-1.35 of the
  usual engineering tables, e.g. roymech.co.uk "Coefficient of friction" and schneider-company.com
  "Coefficient of friction reference chart"); the same for part on table (an aluminium plate).

Flush faces must not jitter. The checker's 0.5 mm shrink is a collision-query device and is not used here:
boxes keep their exact sizes and a zero contact margin, so two flush faces start in contact (distance 0)
at zero force and the resting load presses them together by the soft-contact depth: a 180 mm profile on
the table sinks 0.0003 mm at the default ``solref`` / ``solimp``, far below the 2 mm threshold. A contact
margin does not work here: in MuJoCo 4.2 the margins of a geom pair add up and ``gap`` does not offset them (measured: a 1 mm
margin on part and table, with or without a 1 mm gap, lifts a profile resting on the table by 1.9 mm).
Contacts use ``solref`` 4 ms and ``solimp`` 0.99: with MuJoCo's default softness a 180 mm beam on a post
tipped with its centre of mass 0.3 mm inside the post's top (the post leans on its soft footing); now it
stays at 0.1 mm inside and tips at 0.1 mm beyond. The welds need ``solimp`` 0.9999: a 20 g bracket
often carries a frame several times its weight, and MuJoCo's constraint softness acts on the lightest
body's acceleration, so at 0.99 a post-and-bracket cantilever whose centre of mass lay 2.6 mm inside its
support tipped over (5 of 1,000 sampled states of ``benchmarks/stability_settle.py``; none at 0.9999).
Contacts have torsional friction (``condim`` 4, 5 mm): with sliding friction only, profiles crossing on a
tall stack crept about the vertical by 2.5 deg in 0.6 s (2 of 1,000 states; MuJoCo's pyramidal cone);
rolling friction (``condim`` 6) stills them too but lets a beam sliding down between two flush posts drag
a post over.

**Why a few hundred steps suffice.** An unstable cluster tips about the edge of its support like an inverted
pendulum: with its centre of mass a height h above the pivot edge and a distance d beyond it, the tilt
from the balance point grows as phi0 * cosh(t / tau), phi0 = atan(d / h), tau = sqrt(I_pivot / (m g L)),
L = sqrt(h^2 + d^2). For the slowest part the level has (a 180 mm profile balanced at its middle on a
post, h = 10 mm): tau = sqrt((0.18^2 / 12 + 0.01^2) / (9.81 * 0.01)) = 0.17 s, and the 2 deg (0.035 rad)
threshold is passed at t = 0.19 s for d = 0.5 mm (the rule's margin) and 0.37 s for d = 0.1 mm. Measured
here: 90 steps (0.18 s) for d = 0.5 mm, 140 for 0.1 mm, 160 for 0.05 mm; a part with no support falls
2 mm in 20 ms. The default, 300 steps of 2 ms = 0.6 s, resolves every centre of mass more than ~0.05 mm
beyond its support edge. A stable set reaches rest within a few contact time constants (``solref`` 4 ms)
and then stays still: the tests step it 3,000 times and hold displacement and final speed.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from asp_gym.checks import check_choice, check_float, check_int
from asp_gym.parts import PartType

__all__ = ["SettleConfig", "SettleResult", "settle_test", "build_settle_model"]

MM = 1e-3


@dataclass(frozen=True)
class SettleConfig:
    """Physics of the settle test.

    :param timestep_s: integration step [s].
    :param friction: sliding friction coefficient of every contact (aluminium on aluminium, see the module).
    :param contact_timeconst_s: ``solref`` time constant of contacts [s] (at least 2 timesteps).
    :param weld_timeconst_s: ``solref`` time constant of the bracket welds [s] (at least 2 timesteps).
    :param contact_dmax: ``solimp`` impedance of contacts (closer to 1: harder, less sinking).
    :param weld_dmax: ``solimp`` impedance of the bracket welds (closer to 1: stiffer).
    :param condim: contact dimensionality (MuJoCo ``condim``: 3 sliding friction, 4 + torsional, 6 + rolling).
    :param cone: friction cone, ``"pyramidal"`` (MuJoCo's default) or ``"elliptic"``.
    :param torsional_mm: torsional friction coefficient [mm] (``condim`` >= 4).
    :param rolling_mm: rolling friction coefficient [mm] (``condim`` 6).
    :param moved_mm: a part whose reference point moved more than this has moved [mm].
    :param moved_deg: a part that turned more than this has moved [deg].
    :param table_half_mm: half the side of the (square) table box [mm].
    """

    timestep_s: float = 0.002
    friction: float = 1.05
    contact_timeconst_s: float = 0.004
    weld_timeconst_s: float = 0.004
    contact_dmax: float = 0.99
    weld_dmax: float = 0.9999
    condim: int = 4
    cone: str = "pyramidal"
    torsional_mm: float = 5.0
    rolling_mm: float = 0.1
    moved_mm: float = 2.0
    moved_deg: float = 2.0
    table_half_mm: float = 2000.0

    def __post_init__(self) -> None:
        check_float("SettleConfig.timestep_s", self.timestep_s, lo=1e-5, hi=0.01)
        check_float("SettleConfig.friction", self.friction, lo=0.0, hi=5.0)
        for name in ("contact_timeconst_s", "weld_timeconst_s"):
            check_float(f"SettleConfig.{name}", getattr(self, name), lo=2 * self.timestep_s, hi=1.0,
                        hint="MuJoCo needs a solref time constant of at least two timesteps")
        for name in ("contact_dmax", "weld_dmax"):
            check_float(f"SettleConfig.{name}", getattr(self, name), lo=0.0001, hi=0.9999)
        check_choice("SettleConfig.condim", self.condim, (3, 4, 6))
        check_choice("SettleConfig.cone", self.cone, ("pyramidal", "elliptic"))
        check_float("SettleConfig.torsional_mm", self.torsional_mm, lo=0.0, hi=100.0)
        check_float("SettleConfig.rolling_mm", self.rolling_mm, lo=0.0, hi=10.0)
        check_float("SettleConfig.moved_mm", self.moved_mm, lo=0.0, lo_open=True)
        check_float("SettleConfig.moved_deg", self.moved_deg, lo=0.0, lo_open=True)
        check_float("SettleConfig.table_half_mm", self.table_half_mm, lo=1.0)


@dataclass(frozen=True)
class SettleResult:
    """What a settle test saw, per part of the assembly.

    :param displacement_mm: (N,) distance moved by the part's bounding-box centre [mm]; 0 for held parts,
        NaN for parts not placed.
    :param rotation_deg: (N,) angle of the part's rotation from its start [deg]; 0 / NaN as above.
    :param speed_mm_s: (N,) linear speed of the part's body origin at the end [mm/s]; 0 / NaN as above.
    :param moved: bitmask of the placed parts that moved more than the thresholds.
    :param placed: bitmask of the placed parts.
    :param held: bitmask of the held (fixed) parts.
    :param steps: simulated steps.
    """

    displacement_mm: np.ndarray = field(repr=False)
    rotation_deg: np.ndarray = field(repr=False)
    speed_mm_s: np.ndarray = field(repr=False)
    moved: int
    placed: int
    held: int
    steps: int

    @property
    def still(self) -> bool:
        """No placed part moved."""
        return self.moved == 0

    @property
    def moved_parts(self) -> tuple[int, ...]:
        """The indices of the parts that moved."""
        return tuple(i for i in range(len(self.displacement_mm)) if self.moved >> i & 1)


def _as_mask(where: str, value: int | Iterable[int], n: int) -> int:
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        mask = int(value)
        if mask < 0 or mask >> n:
            raise ValueError(f"settle_test: {where}={mask:#x} names parts outside 0..{n - 1}; "
                             f"pass a bitmask of the assembly's {n} parts or a list of indices")
        return mask
    mask = 0
    for i in value:
        check_int(f"settle_test: {where} index", i, lo=0, hi=n - 1)
        mask |= 1 << int(i)
    return mask


def _friction(cfg: SettleConfig) -> list[float]:
    return [cfg.friction, cfg.torsional_mm * MM, cfg.rolling_mm * MM]


def _box_inertia(boxes_m: np.ndarray, masses: np.ndarray, com_m: np.ndarray) -> np.ndarray:
    """Full inertia (xx, yy, zz, xy, xz, yz) of uniform boxes (x0, x1, y0, y1, z0, z1) about ``com_m``."""
    total = np.zeros((3, 3))
    for box, m in zip(boxes_m, masses, strict=True):
        size = box[1::2] - box[0::2]
        centre = (box[1::2] + box[0::2]) / 2 - com_m
        own = np.diag([size[1] ** 2 + size[2] ** 2, size[0] ** 2 + size[2] ** 2, size[0] ** 2 + size[1] ** 2])
        total += m * own / 12 + m * (centre @ centre * np.eye(3) - np.outer(centre, centre))
    return np.array([total[0, 0], total[1, 1], total[2, 2], total[0, 1], total[0, 2], total[1, 2]])


def _add_part(spec: Any, i: int, part: Any, static: bool, cfg: SettleConfig) -> None:
    centre = np.array([part.x_mm, part.y_mm, part.z_mm]) * MM
    body = spec.worldbody.add_body(name=f"part{i}", pos=centre.tolist())
    boxes = np.array(part.collision_boxes_mm, dtype=float).reshape(-1, 6) * MM
    for k, box in enumerate(boxes):
        half = (box[1::2] - box[0::2]) / 2
        body.add_geom(name=f"part{i}_box{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=half.tolist(),
                      pos=((box[1::2] + box[0::2]) / 2 - centre).tolist(),
                      friction=_friction(cfg), condim=cfg.condim, margin=0.0, solref=[cfg.contact_timeconst_s, 1.0],
                      solimp=[cfg.contact_dmax, cfg.contact_dmax, 0.001, 0.5, 2.0])
    if static:
        return
    body.add_freejoint(name=f"part{i}_free")
    volumes = np.prod(boxes[:, 1::2] - boxes[:, 0::2], axis=1)
    masses = float(part.mass_kg) * volumes / volumes.sum()
    com = np.asarray(part.com_mm, dtype=float) * MM
    body.explicitinertial = True
    body.mass = float(part.mass_kg)
    body.ipos = (com - centre).tolist()
    body.fullinertia = _box_inertia(boxes, masses, com).tolist()


def build_settle_model(assembly: Any, placed: int, held: int, config: SettleConfig = SettleConfig()) -> mujoco.MjModel:
    """The compiled settle model of ``assembly`` with the parts of bitmask ``placed`` (those of ``held`` fixed).

    Bodies are named ``part{i}`` after the assembly's part index. See the module for the model.
    """
    spec = mujoco.MjSpec()
    spec.option.timestep = config.timestep_s
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if config.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    half = config.table_half_mm * MM
    spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, half, 0.02],
                            pos=[0.0, 0.0, -0.02], friction=_friction(config), condim=config.condim,
                            margin=0.0, solref=[config.contact_timeconst_s, 1.0],
                            solimp=[config.contact_dmax, config.contact_dmax, 0.001, 0.5, 2.0])
    parts = assembly.parts
    members = [i for i in range(len(parts)) if placed >> i & 1]
    for i in members:
        _add_part(spec, i, parts[i], bool(held >> i & 1), config)
    touching = np.asarray(assembly.touching, dtype=bool)
    for i in members:
        for j in members:
            if j <= i or not touching[i, j]:
                continue
            if PartType.ANGLE_BRACKET not in (parts[i].type, parts[j].type):
                continue
            spec.add_exclude(bodyname1=f"part{i}", bodyname2=f"part{j}")
            if held >> i & 1 and held >> j & 1:
                continue
            spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                              name1=f"part{i}", name2=f"part{j}", solref=[config.weld_timeconst_s, 1.0],
                              solimp=[config.weld_dmax, config.weld_dmax, 0.001, 0.5, 2.0], data=_WELD_DATA)
    return spec.compile()


_WELD_DATA = [0.0] * 10 + [1.0, 0.0]
"""Weld data: anchor at body 1's origin, relative pose from the model's reference pose (a zero quaternion),
torque scale 1 (MjSpec's default data is all zeros, i.e. torque scale 0: a weld that lets the bodies turn)."""


def _rotation_deg(quat: np.ndarray) -> float:
    return float(np.degrees(2.0 * np.arccos(min(1.0, abs(float(quat[0]))))))


def settle_test(assembly: Any, placed: int | Iterable[int], held: int | Iterable[int] = (), steps: int = 300,
                config: SettleConfig = SettleConfig()) -> SettleResult:
    """Drop the placed parts of ``assembly`` under gravity for ``steps`` steps, with ``held`` parts fixed.

    :param assembly: an ``Assembly3D`` (anything with ``.parts`` of ``Part3D`` and ``.touching``).
    :param placed: the placed parts, a bitmask or an iterable of part indices.
    :param held: the held parts (fixed in place), a subset of ``placed``, as a bitmask or indices.
    :param steps: simulated steps of ``config.timestep_s``.
    :param config: the physics (:class:`SettleConfig`).
    :returns: per part displacement and rotation, and the ``moved`` bitmask.
    """
    n = len(assembly.parts)
    placed_mask, held_mask = _as_mask("placed", placed, n), _as_mask("held", held, n)
    if held_mask & ~placed_mask:
        raise ValueError(f"settle_test: held parts {held_mask & ~placed_mask:#x} are not placed; "
                         "hold only placed parts")
    check_int("settle_test: steps", steps, lo=1)
    model = build_settle_model(assembly, placed_mask, held_mask, config)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    start = data.xpos.copy()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    disp, rot, speed = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    moved = 0
    for i in range(n):
        if not placed_mask >> i & 1:
            continue
        body = model.body(f"part{i}").id
        disp[i] = float(np.linalg.norm(data.xpos[body] - start[body])) / MM
        rot[i] = _rotation_deg(data.xquat[body])
        dof = model.body_dofadr[body]
        speed[i] = 0.0 if dof < 0 else float(np.linalg.norm(data.qvel[dof:dof + 3])) / MM
        if disp[i] > config.moved_mm or rot[i] > config.moved_deg:
            moved |= 1 << i
    return SettleResult(displacement_mm=disp, rotation_deg=rot, speed_mm_s=speed, moved=moved, placed=placed_mask,
                        held=held_mask, steps=steps)
