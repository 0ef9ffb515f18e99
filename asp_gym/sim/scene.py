"""MuJoCo scenes with ``mujoco.MjSpec``: table, parts, robot, held-part geoms.

Two ways to get a scene for an assembly: :func:`build_scene` compiles one model holding exactly the
requested parts as static geoms (used by the direct check and rendering); :func:`build_slot_scene`
compiles once a model whose parts are mocap bodies, moved onto each new assembly (used by the cached
validity table, where it saves a compilation per assembly). Editing a compiled model's geom sizes or
positions would silently miss contacts (bounding volumes are fixed at compile time); moving mocap bodies
does not. Collision filtering uses contype/conaffinity bits:

* robot collision geoms (arm links from link2 on, gripper palm, fingers): ``contype=1, conaffinity=0``
  (so the robot never collides with itself here);
* table and part geoms: ``contype=0, conaffinity=1`` (static-static pairs are never tested anyway);
* held-part geoms, one per distinct (part type, grasp placement), sit on the gripper body with
  ``contype=0`` and are switched to ``contype=1`` while their grasp is being checked.

Part geoms are shrunk by ``shrink_mm`` (default 0.5 mm) on every side so that parts resting on the table
or flush against a neighbour do not count as colliding; the held part is shrunk the same way.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from asp_gym.assembly import TABLE_BOUNDS_MM, Assembly, Part
from asp_gym.parts import FLAT_PART_TYPES, PART_DIMS, PartType
from asp_gym.sim.grasps import GraspVariant, grasp_variants, held_part_box_tool
from asp_gym.sim.robot import RobotSpec

__all__ = [
    "SceneModel",
    "SceneTemplate",
    "SlotScene",
    "scene_template",
    "build_scene",
    "build_slot_scene",
    "PART_RGBA",
    "ROBOT_PREFIX",
]

ROBOT_PREFIX = "robot/"
PART_RGBA = {
    PartType.SHORT_PROFILE: (0.72, 0.75, 0.80, 1.0),
    PartType.LONG_PROFILE: (0.55, 0.60, 0.68, 1.0),
    PartType.ANGLE_BRACKET: (0.85, 0.62, 0.25, 1.0),
}
TABLE_THICKNESS_M = 0.04


def _yaw_quat(yaw_rad: float) -> list[float]:
    return [math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)]


def held_key(ptype: PartType, v: GraspVariant) -> tuple:
    """Held-part geoms are shared by variants that put the part at the same place in the tool frame."""
    cx = (-v.offset_mm if not v.flip else v.offset_mm) if v.across else 0.0
    return (int(ptype), v.across, cx)


@dataclass
class SceneModel:
    """A compiled scene and the index maps the checker needs."""

    model: mujoco.MjModel
    data: mujoco.MjData
    arm_qpos: np.ndarray  # (7,) qpos addresses of the arm joints
    finger_qpos: np.ndarray  # (2,) qpos addresses of the finger joints
    tcp_site: int
    part_geoms: dict[int, list[int]]  # part index -> geom ids (collision)
    table_geom: int
    held_geoms: dict[tuple, int] = field(default_factory=dict)  # held_key -> geom id
    geom_owner: np.ndarray | None = None  # geom id -> part index (>= 0), -2 table, -1 other


def _add_part_geoms(body, i: int, part: Part, shrink_mm: float, rgba, collide: bool, visual: bool) -> list:
    d = PART_DIMS[part.type]
    yaw = math.radians(part.yaw_deg)
    pos = [part.x_mm / 1000.0, part.y_mm / 1000.0, d.height_mm / 2000.0]
    geoms = []
    if collide:
        g = body.add_geom(
            name=f"part{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[(d.length_mm / 2 - shrink_mm) / 1000, (d.width_mm / 2 - shrink_mm) / 1000,
                  (d.height_mm / 2 - shrink_mm) / 1000],
            pos=pos,
            quat=_yaw_quat(yaw),
            contype=0,
            conaffinity=1,
            group=3 if visual else 0,
            rgba=rgba,
        )
        geoms.append(g)
    if visual:
        geoms += _add_part_visual(body, f"part{i}_vis", part, rgba)
    return geoms


def _add_part_visual(body, prefix: str, part: Part, rgba) -> list:
    """Visual geometry: profiles as boxes with a darker slot line, brackets as an L with a rib."""
    d = PART_DIMS[part.type]
    yaw = math.radians(part.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    out = []

    def box(name, local_xyz_mm, half_mm, color):
        lx, ly, lz = local_xyz_mm
        pos = [(part.x_mm + c * lx - s * ly) / 1000, (part.y_mm + s * lx + c * ly) / 1000, lz / 1000]
        return body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[h / 1000 for h in half_mm],
                             pos=pos, quat=_yaw_quat(yaw), contype=0, conaffinity=0, group=1, rgba=color)

    if part.type == PartType.ANGLE_BRACKET:
        t = 3.0
        out.append(box(f"{prefix}_foot", (0, 0, t / 2), (d.length_mm / 2, d.width_mm / 2, t / 2), rgba))
        out.append(box(f"{prefix}_leg", (-d.length_mm / 2 + t / 2, 0, d.height_mm / 2),
                       (t / 2, d.width_mm / 2, d.height_mm / 2), rgba))
        out.append(box(f"{prefix}_rib", (-d.length_mm / 4, 0, d.height_mm / 4),
                       (d.length_mm / 4, 1.5, d.height_mm / 4), rgba))
    else:
        out.append(box(prefix, (0, 0, d.height_mm / 2), (d.length_mm / 2, d.width_mm / 2, d.height_mm / 2),
                       rgba))
        dark = (rgba[0] * 0.5, rgba[1] * 0.5, rgba[2] * 0.5, rgba[3])
        out.append(box(f"{prefix}_slot", (0, 0, d.height_mm + 0.2), (d.length_mm / 2 - 1, 3.0, 0.2), dark))
    return out


@dataclass
class SceneTemplate:
    """Everything of a scene but the parts: world, table, lights, robot and held-part geoms (an MjSpec
    that :func:`build_scene` copies, so that per-assembly work is adding parts and compiling)."""

    spec: mujoco.MjSpec
    held_names: dict[tuple, str]
    robot: RobotSpec
    shrink_mm: float
    visual: bool


def scene_template(
    robot: RobotSpec,
    *,
    held: Iterable[tuple[PartType, GraspVariant]] | None = None,
    held_enabled: bool = False,
    shrink_mm: float = 0.5,
    visual: bool = False,
    robot_mjspec: mujoco.MjSpec | None = None,
) -> SceneTemplate:
    """The part-independent scene.

    :param held: held-part geoms to add to the gripper (default: one per distinct grasp placement of every
        part type).
    :param held_enabled: give held geoms ``contype=1`` from the start (direct checks with one held geom).
    :param shrink_mm: held-part shrink on every side [mm] (parts use the same value).
    :param visual: add lights for rendering.
    :param robot_mjspec: an already parsed robot spec to copy (saves re-reading the MJCF file).
    """
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.option.timestep = 0.002
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    wb = spec.worldbody
    xmin, xmax, ymin, ymax = (v / 1000.0 for v in TABLE_BOUNDS_MM)
    wb.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[(xmax - xmin) / 2, (ymax - ymin) / 2, TABLE_THICKNESS_M / 2],
        pos=[(xmax + xmin) / 2, (ymax + ymin) / 2, -TABLE_THICKNESS_M / 2],
        contype=0,
        conaffinity=1,
        rgba=[0.93, 0.92, 0.88, 1.0],
    )
    if visual:
        wb.add_light(name="key", pos=[0.4, -0.6, 1.8], dir=[-0.1, 0.3, -1.0], diffuse=[0.8, 0.8, 0.8],
                     castshadow=False)
        wb.add_light(name="fill", pos=[0.6, 0.8, 1.5], dir=[0.0, -0.5, -1.0], diffuse=[0.4, 0.4, 0.4],
                     castshadow=False)
    rspec = robot_mjspec.copy() if robot_mjspec is not None else robot.load_spec()
    spec.option.integrator = rspec.option.integrator
    gripper = rspec.body("gripper")
    site = rspec.site(robot.tool_site)
    site_pos = np.array(site.pos, dtype=float)
    site_mat = np.zeros(9)
    mujoco.mju_quat2Mat(site_mat, np.array(site.quat, dtype=float))
    site_mat = site_mat.reshape(3, 3)
    if held is None:
        held = [(t, v) for t in FLAT_PART_TYPES for v in grasp_variants(t, robot.gripper_max_opening_mm)]
    held_names: dict[tuple, str] = {}
    for ptype, v in held:
        key = held_key(ptype, v)
        if key in held_names:
            continue
        centre, half = held_part_box_tool(ptype, v, shrink_mm)
        name = f"held_t{key[0]}_{'a' if key[1] else 'l'}{key[2]:+.0f}"
        gripper.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(half),
            pos=list(site_pos + site_mat @ centre),
            quat=list(site.quat),
            contype=1 if held_enabled else 0,
            conaffinity=0,
            group=3,
            mass=0.0,
            density=0.0,
        )
        held_names[key] = name
    frame = wb.add_frame(pos=list(robot.base_pos_m), quat=_yaw_quat(math.radians(robot.base_yaw_deg)))
    frame.attach_body(rspec.body("base"), ROBOT_PREFIX, "")
    return SceneTemplate(spec, held_names, robot, float(shrink_mm), bool(visual))


def build_scene(
    template: SceneTemplate,
    assembly: Assembly,
    *,
    parts: Iterable[int] | None = None,
    ghosts: bool = False,
) -> SceneModel:
    """Compile the scene of ``assembly`` on a copy of ``template``.

    :param parts: indices of parts present as static geoms (default: all).
    :param ghosts: with a visual template, also add every part as a non-colliding visual ghost
        (``part{i}_ghost``).
    """
    present = list(range(assembly.num_parts)) if parts is None else sorted(set(int(i) for i in parts))
    robot, visual = template.robot, template.visual
    spec = template.spec.copy()
    wb = spec.worldbody
    for i in present:
        p = assembly.parts[i]
        _add_part_geoms(wb, i, p, template.shrink_mm, PART_RGBA[p.type], collide=True, visual=visual)
    if visual and ghosts:
        for i, p in enumerate(assembly.parts):
            _add_part_visual(wb, f"part{i}_ghost", p, (0.35, 0.65, 1.0, 0.35))
    model = spec.compile()
    data = mujoco.MjData(model)
    jid = [model.joint(ROBOT_PREFIX + n).id for n in robot.arm_joints]
    fid = [model.joint(ROBOT_PREFIX + n).id for n in robot.finger_joints]
    part_geoms = {i: [model.geom(f"part{i}").id] for i in present}
    owner = np.full(model.ngeom, -1, dtype=np.int64)
    for i, gs in part_geoms.items():
        owner[gs] = i
    table_id = model.geom("table").id
    owner[table_id] = -2
    return SceneModel(
        model=model,
        data=data,
        arm_qpos=np.array([model.jnt_qposadr[j] for j in jid]),
        finger_qpos=np.array([model.jnt_qposadr[j] for j in fid]),
        tcp_site=model.site(ROBOT_PREFIX + robot.tool_site).id,
        part_geoms=part_geoms,
        table_geom=table_id,
        held_geoms={k: model.geom(ROBOT_PREFIX + n).id for k, n in template.held_names.items()},
        geom_owner=owner,
    )


PARKED_Z_M = -5.0
"""Height at which unused part slots wait, far below the table [m]."""


@dataclass
class SlotScene:
    """A scene compiled once, whose parts are mocap bodies ("slots") moved per assembly.

    Each part type has a number of mocap bodies ("slots", see :func:`build_slot_scene`) carrying one
    collision box of that type's (shrunk) size. :meth:`load` moves one slot onto every part of an assembly and parks the others far
    below the table, so an assembly costs no model compilation. Moving a mocap body moves its geoms'
    bounding volumes with it (unlike editing geom positions in a compiled model), so contacts are exact;
    robot-vs-mocap pairs are tested (only static-static pairs are skipped).
    """

    scene: SceneModel
    slot_geoms: dict[int, list[int]]  # part type -> geom id per slot
    slot_mocap: dict[int, list[int]]  # part type -> mocap id per slot

    def load(self, assembly: Assembly) -> dict[int, int]:
        """Put the parts of ``assembly`` into slots; returns part index -> geom id. Updates
        ``scene.geom_owner`` and ``scene.part_geoms``."""
        d, owner = self.scene.data, self.scene.geom_owner
        used = {t: 0 for t in self.slot_geoms}
        part_geom: dict[int, int] = {}
        for g_list in self.slot_geoms.values():
            owner[g_list] = -1
        for i, p in enumerate(assembly.parts):
            t = int(p.type)
            j = used[t]
            used[t] += 1
            mid = self.slot_mocap[t][j]
            d.mocap_pos[mid] = (p.x_mm / 1000.0, p.y_mm / 1000.0, PART_DIMS[p.type].height_mm / 2000.0)
            d.mocap_quat[mid] = _yaw_quat(math.radians(p.yaw_deg))
            g = self.slot_geoms[t][j]
            owner[g] = i
            part_geom[i] = g
        for t, n in used.items():
            for mid in self.slot_mocap[t][n:]:
                d.mocap_pos[mid] = (0.0, 0.0, PARKED_Z_M)
        self.scene.part_geoms = {i: [g] for i, g in part_geom.items()}
        return part_geom


def build_slot_scene(template: SceneTemplate, slots: dict[PartType, int] | int) -> SlotScene:
    """Compile ``template`` with parked mocap part slots: ``slots[t]`` for part type ``t`` (or the same
    number for every type). Unused slots still cost kinematics and broadphase time, so callers keep a
    few scenes of different capacities rather than one large one."""
    if isinstance(slots, int):
        slots = {t: slots for t in FLAT_PART_TYPES}
    spec = template.spec.copy()
    wb = spec.worldbody
    names: dict[int, list[str]] = {}
    for t in FLAT_PART_TYPES:
        d = PART_DIMS[t]
        half = [(d.length_mm / 2 - template.shrink_mm) / 1000, (d.width_mm / 2 - template.shrink_mm) / 1000,
                (d.height_mm / 2 - template.shrink_mm) / 1000]
        names[int(t)] = []
        for j in range(int(slots.get(t, 0))):
            body = wb.add_body(name=f"slot_t{int(t)}_{j}", mocap=True, pos=[0.0, 0.0, PARKED_Z_M])
            body.add_geom(name=f"slot_t{int(t)}_{j}_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=half,
                          contype=0, conaffinity=1, rgba=PART_RGBA[t])
            names[int(t)].append(f"slot_t{int(t)}_{j}")
    model = spec.compile()
    data = mujoco.MjData(model)
    robot = template.robot
    jid = [model.joint(ROBOT_PREFIX + n).id for n in robot.arm_joints]
    fid = [model.joint(ROBOT_PREFIX + n).id for n in robot.finger_joints]
    owner = np.full(model.ngeom, -1, dtype=np.int64)
    table_id = model.geom("table").id
    owner[table_id] = -2
    scene = SceneModel(
        model=model,
        data=data,
        arm_qpos=np.array([model.jnt_qposadr[j] for j in jid]),
        finger_qpos=np.array([model.jnt_qposadr[j] for j in fid]),
        tcp_site=model.site(ROBOT_PREFIX + robot.tool_site).id,
        part_geoms={},
        table_geom=table_id,
        held_geoms={k: model.geom(ROBOT_PREFIX + n).id for k, n in template.held_names.items()},
        geom_owner=owner,
    )
    return SlotScene(
        scene=scene,
        slot_geoms={t: [model.geom(n + "_geom").id for n in ns] for t, ns in names.items()},
        slot_mocap={t: [int(model.body_mocapid[model.body(n).id]) for n in ns] for t, ns in names.items()},
    )
