"""MuJoCo scenes of the 3D level: the robot with menagerie-sized capsules and self-collision, the table, the
parts as their collision boxes (the bracket as its L), one holder volume per part and the held parts on the gripper.

The flat level's robot files and scenes (:mod:`asp_gym.sim.scene`) are untouched: the 3D robot is a copy of
the robot's ``MjSpec`` changed here, in memory.

* Arm capsules are enlarged to at least :data:`MENAGERIE_RADII_M` (the largest collision sphere of each link
  of mujoco_menagerie's ``kuka_iiwa_14``; sources in ``assets/kuka_iiwa7/README.md``).
* Collision bits: robot geoms ``contype=3, conaffinity=2`` (so robot-robot pairs are tested: self-collision;
  MuJoCo skips parent-child body pairs; the two fingers, and links 5 / 7 across the joint-6 housing, are
  excluded), held-part geoms
  ``contype=1, conaffinity=2`` (they hit parts, the table and the arm links, not the gripper holding them),
  table / parts / holders ``contype=0, conaffinity=1``. Robot and held geoms carry a margin (the checker's
  ``margin_mm``) so that contacts come with distances up to it (conservative advancement along the transit).
* :attr:`Scene3D.chain`: the arm link a geom moves with (gripper, fingers and held part: 7; others -1), for the
  transit's per-pair displacement bound.
* Geom owners (:attr:`Scene3D.owner`): part ``i`` -> ``i``, the holder of part ``h`` -> ``N + h``, the table
  -> ``-2``, robot and held geoms -> ``-1``.
* Part boxes, held boxes and holders are shrunk by ``shrink_mm`` per side (flush faces do not collide).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from asp_gym.assembly import TABLE_BOUNDS_MM
from asp_gym.sim.motion3d import PartPose
from asp_gym.sim.robot import RobotSpec
from asp_gym.sim.scene import ROBOT_PREFIX, TABLE_THICKNESS_M

__all__ = ["MENAGERIE_RADII_M", "HOLDER_GROW_MM", "HOLDER_HEIGHT_MM", "Scene3D", "robot_spec_3d", "build_scene3d",
           "holder_box_mm", "set_held", "enable_held"]

MENAGERIE_RADII_M = {"link2": 0.095, "link3": 0.075, "link4": 0.078, "link5": 0.075, "link6": 0.08, "link7": 0.06}
"""Smallest collision radius per arm link on the 3D level [m]: the largest sphere of that link in
mujoco_menagerie ``kuka_iiwa_14/iiwa14.xml`` (link7 is a cylinder here; its radius is raised the same way)."""

HOLDER_GROW_MM = 10.0
"""A holder's footprint: the held part's top face grown by this much on each side in x and y [mm]."""

HOLDER_HEIGHT_MM = 250.0
"""A holder reaches from the held part's top this high [mm] (a second gripper or a clamp from above)."""


@dataclass
class Scene3D:
    """A compiled 3D scene and its index maps (ids are of ``model``)."""

    model: mujoco.MjModel
    data: mujoco.MjData
    arm_qpos: np.ndarray  # (7,)
    finger_qpos: np.ndarray  # (2,)
    tcp_site: int
    owner: np.ndarray  # (ngeom,) int64, see the module docstring
    part_geoms: dict[int, list[int]]
    holder_geoms: dict[int, int]
    held_geoms: list[list[int]]  # per held set, its geom ids
    chain: np.ndarray  # (ngeom,) int64: k for geoms moving with link k (gripper, fingers, held: 7), else -1
    pair_owner3: np.ndarray = None  # (ngeom, ngeom) int64: the pair's obstacle owner + 3 (0: table or self)
    pair_class: np.ndarray = None  # (ngeom, ngeom) int64: 9 * (lower link + 1) + (higher link + 1) (links -1 for
    # obstacles and the table; an index into a transit's per-pair rates)
    held: int = -1  # the held set in use (-1: none)
    pair_key: np.ndarray = None  # (2,) int64 (ngeom, 1): a contact's geom pair -> its index in the flat tables
    pair_owner3_flat: np.ndarray = None  # pair_owner3 raveled
    pair_class_flat: np.ndarray = None  # pair_class raveled
    margin_geoms: np.ndarray = None  # geoms compiled with the margin (robot and held geoms)
    arm_joints: np.ndarray = None  # (7,) joint ids of the arm
    arm_index: slice | np.ndarray = None  # arm_qpos as a slice when contiguous (cheaper to assign)
    finger_index: slice | np.ndarray = None  # finger_qpos likewise
    arm_joint_index: slice | np.ndarray = None  # arm_joints likewise
    owner3_geoms: list[np.ndarray] = None  # per owner + 3 (as pair_owner3), the geoms of that obstacle

    def __post_init__(self) -> None:
        self.pair_key = np.array([self.model.ngeom, 1], dtype=np.int64)
        self.pair_owner3_flat = self.pair_owner3.ravel()
        self.pair_class_flat = self.pair_class.ravel()
        self.margin_geoms = np.flatnonzero(self.model.geom_margin > 0.0)
        self.arm_index, self.finger_index = _as_slice(self.arm_qpos), _as_slice(self.finger_qpos)
        self.arm_joints = np.array([int(np.flatnonzero(self.model.jnt_qposadr == a)[0]) for a in self.arm_qpos])
        self.arm_joint_index = _as_slice(self.arm_joints)
        self.owner3_geoms = [np.flatnonzero(self.owner == o - 3) if o >= 3 else np.zeros(0, dtype=np.int64)
                             for o in range(int(self.owner.max()) + 4)]


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    lo = int(index[0])
    return slice(lo, lo + len(index)) if np.array_equal(index, np.arange(lo, lo + len(index))) else index


def robot_spec_3d(robot: RobotSpec, margin_m: float) -> mujoco.MjSpec:
    """The robot's MjSpec for the 3D level: capsules at least :data:`MENAGERIE_RADII_M`, self-collision bits,
    margins (see the module docstring)."""
    spec = robot.load_spec()
    for g in spec.geoms:
        if g.classname.name != "collision" or (g.contype == 0 and g.conaffinity == 0):
            continue
        if g.name in MENAGERIE_RADII_M:
            g.size[0] = max(float(g.size[0]), MENAGERIE_RADII_M[g.name])
        g.contype, g.conaffinity, g.margin = 3, 2, float(margin_m)
    spec.add_exclude(bodyname1="finger_left", bodyname2="finger_right")
    # links 5 and 7 sandwich the joint-6 housing: at menagerie radii their capsule ends overlap at every wrist
    # angle (4 mm with the wrist straight), a modelling artefact, not a collision
    spec.add_exclude(bodyname1="link5", bodyname2="link7")
    return spec


def holder_box_mm(pose: PartPose) -> tuple[float, float, float, float, float, float]:
    """The holder volume of a part: ``(x0, x1, y0, y1, z0, z1)`` [mm]."""
    x0, x1, y0, y1, _, z1 = pose.box_mm
    g = HOLDER_GROW_MM
    return (x0 - g, x1 + g, y0 - g, y1 + g, z1, z1 + HOLDER_HEIGHT_MM)


def _add_box(body, name: str, box_mm, shrink_mm: float, **kw):
    lo, hi = np.array(box_mm[0::2], dtype=float), np.array(box_mm[1::2], dtype=float)
    return body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=list((hi - lo) / 2000.0 - shrink_mm / 1000.0),
                         pos=list((hi + lo) / 2000.0), **kw)


def build_scene3d(
    robot: RobotSpec,
    robot_mjspec: mujoco.MjSpec,
    poses: Sequence[PartPose],
    *,
    present: Iterable[int],
    holders: Iterable[int],
    shrink_mm: float,
    margin_m: float,
    held_sets: Iterable[Sequence[tuple[np.ndarray, np.ndarray]]] = (),
) -> Scene3D:
    """Compile a scene with the parts ``present`` and the holders of the parts ``holders`` (the others are
    left out). ``held_sets``: held parts, each a list of boxes in the tool frame
    (:func:`~asp_gym.sim.motion3d.held_boxes_tool`), compiled onto the gripper switched off (:func:`set_held`
    picks one). Geometry is never edited in a compiled model: MuJoCo's bounding volumes would go stale."""
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    wb = spec.worldbody
    xmin, xmax, ymin, ymax = (v / 1000.0 for v in TABLE_BOUNDS_MM)
    wb.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[(xmax - xmin) / 2, (ymax - ymin) / 2, TABLE_THICKNESS_M / 2],
                pos=[(xmax + xmin) / 2, (ymax + ymin) / 2, -TABLE_THICKNESS_M / 2], contype=0, conaffinity=1)
    rspec = robot_mjspec.copy()
    spec.option.integrator = rspec.option.integrator
    gripper, site = rspec.body("gripper"), rspec.site(robot.tool_site)
    site_pos = np.array(site.pos, dtype=float)
    site_mat = np.zeros(9)
    mujoco.mju_quat2Mat(site_mat, np.array(site.quat, dtype=float))
    site_mat = site_mat.reshape(3, 3)
    held_sets = list(held_sets)
    for j, boxes in enumerate(held_sets):
        for b, (centre, half) in enumerate(boxes):
            gripper.add_geom(name=f"held{j}_{b}", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(half),
                             pos=list(site_pos + site_mat @ centre), quat=list(site.quat), contype=1, conaffinity=2,
                             margin=float(margin_m), group=3, mass=0.0, density=0.0)
    frame = wb.add_frame(pos=list(robot.base_pos_m),
                         quat=[np.cos(np.radians(robot.base_yaw_deg) / 2), 0.0, 0.0,
                               np.sin(np.radians(robot.base_yaw_deg) / 2)])
    frame.attach_body(rspec.body("base"), ROBOT_PREFIX, "")
    present = sorted(set(int(i) for i in present))
    holders = sorted(set(int(h) for h in holders))
    for i in present:
        for b, bx in enumerate(poses[i].boxes_mm):
            _add_box(wb, f"part{i}_{b}", bx, shrink_mm, contype=0, conaffinity=1)
    for h in holders:
        _add_box(wb, f"holder{h}", holder_box_mm(poses[h]), shrink_mm, contype=0, conaffinity=1)
    model = spec.compile()
    n = len(poses)
    owner = np.full(model.ngeom, -1, dtype=np.int64)
    owner[model.geom("table").id] = -2
    part_geoms = {i: [model.geom(f"part{i}_{b}").id for b in range(len(poses[i].boxes_mm))] for i in present}
    for i, gs in part_geoms.items():
        owner[gs] = i
    holder_geoms = {h: model.geom(f"holder{h}").id for h in holders}
    for h, gid in holder_geoms.items():
        owner[gid] = n + h
    jid = [model.joint(ROBOT_PREFIX + j).id for j in robot.arm_joints]
    fid = [model.joint(ROBOT_PREFIX + j).id for j in robot.finger_joints]
    # compiled colliding (MuJoCo leaves geoms compiled with contype = conaffinity = 0 out of its bounding
    # volumes: switching them on later finds no contacts, measured), then switched off until chosen
    for j in range(len(held_sets)):
        for b in range(len(held_sets[j])):
            gid = model.geom(ROBOT_PREFIX + f"held{j}_{b}").id
            model.geom_contype[gid], model.geom_conaffinity[gid] = 0, 0
    chain = np.full(model.ngeom, -1, dtype=np.int64)
    for gid in range(model.ngeom):
        body = model.body(int(model.geom_bodyid[gid])).name
        if body.startswith(ROBOT_PREFIX + "link"):
            chain[gid] = int(body[len(ROBOT_PREFIX) + 4:])
        elif body.startswith(ROBOT_PREFIX) and body != ROBOT_PREFIX + "base":
            chain[gid] = 7
    return Scene3D(model, mujoco.MjData(model), model.jnt_qposadr[jid].copy(), model.jnt_qposadr[fid].copy(),
                   model.site(ROBOT_PREFIX + robot.tool_site).id, owner, part_geoms, holder_geoms,
                   [[model.geom(ROBOT_PREFIX + f"held{j}_{b}").id for b in range(len(bx))]
                    for j, bx in enumerate(held_sets)], chain, *_pair_tables(owner, chain))


def _pair_tables(owner: np.ndarray, chain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:attr:`Scene3D.pair_owner3` and :attr:`Scene3D.pair_class`."""
    own = np.maximum.outer(owner, owner)  # obstacles >= 0, robot -1, table -2 (it only meets the robot)
    own3 = np.where(own < 0, 0, own + 3)
    lo, hi = np.minimum.outer(chain, chain), np.maximum.outer(chain, chain)
    cls = np.where(hi >= 0, 9 * (np.maximum(lo, -1) + 1) + (hi + 1), 0)
    return own3.astype(np.int64), cls.astype(np.int64)


def set_held(scene: Scene3D, index: int) -> None:
    """Choose the held set ``index`` (``-1``: none) and switch it on."""
    enable_held(scene, False)
    scene.held = int(index)
    enable_held(scene, True)


def enable_held(scene: Scene3D, on: bool) -> None:
    """Switch the chosen held set on (``contype=1, conaffinity=2``) or off (the part has been released)."""
    if scene.held < 0:
        return
    gids = scene.held_geoms[scene.held]
    scene.model.geom_contype[gids], scene.model.geom_conaffinity[gids] = (1, 2) if on else (0, 0)
