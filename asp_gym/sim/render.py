"""Offscreen rendering of an assembly scene (``MUJOCO_GL=egl``): placed parts solid, pending parts as
ghosts, the arm at a given configuration, optionally one part carried by the gripper."""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np

from asp_gym.assembly import Assembly
from asp_gym.sim.robot import RobotSpec, get_robot
from asp_gym.sim.scene import build_scene, scene_template

__all__ = ["SceneRenderer", "framing_camera", "save_png"]


class SceneRenderer:
    """Renders assemblies with a MuJoCo offscreen context (created lazily, one scene model per assembly).

    :param robot: robot spec or name.
    :param height, width: frame size [px] (at most 960 x 1280, the scene's offscreen buffer).
    :param antialias: multisample the frame (MuJoCo's 4 offscreen samples); False renders with
        ``offsamples = 0``, about a third faster (used for animations).
    :param sites: draw the model's sites (the tool centre point shows as a small dot).
    """

    def __init__(self, robot: RobotSpec | str | None = None, height: int = 480, width: int = 640, *,
                 antialias: bool = True, sites: bool = True) -> None:
        self.robot = get_robot(robot)
        self.height, self.width = int(height), int(width)
        self.antialias = bool(antialias)
        self._option: mujoco.MjvOption | None = None
        if not sites:
            self._option = mujoco.MjvOption()
            self._option.sitegroup[:] = 0
        self._assembly: Assembly | None = None
        self._scene = None
        self._template = None
        self._renderer: mujoco.Renderer | None = None
        self._solid: dict[int, list[int]] = {}
        self._ghost: dict[int, list[int]] = {}

    def _load(self, assembly: Assembly) -> None:
        if self._renderer is not None:
            self._renderer.close()
        if self._template is None:
            self._template = scene_template(self.robot, held=[], visual=True)
        self._scene = build_scene(self._template, assembly, ghosts=True)
        m = self._scene.model
        self._solid = {i: [] for i in range(assembly.num_parts)}
        self._ghost = {i: [] for i in range(assembly.num_parts)}
        for g in range(m.ngeom):
            name = m.geom(g).name
            if name.startswith("part") and ("_vis" in name or "_ghost" in name):
                i = int(name[4:].split("_")[0])
                (self._ghost if "_ghost" in name else self._solid)[i].append(g)
        self._alpha = m.geom_rgba[:, 3].copy()
        if not self.antialias:
            m.vis.quality.offsamples = 0
        self._renderer = mujoco.Renderer(m, self.height, self.width)
        self._assembly = assembly

    def render(
        self,
        assembly: Assembly,
        state: int,
        arm_q: np.ndarray | None = None,
        *,
        held: tuple[int, np.ndarray] | None = None,
        camera: mujoco.MjvCamera | None = None,
    ) -> np.ndarray:
        """An RGB frame (H, W, 3) uint8 of ``assembly`` in ``state`` with the arm at ``arm_q``.

        :param assembly: the assembly (its scene model is compiled on first use and kept).
        :param state: bitmask of placed parts (drawn solid; the others are drawn as ghosts).
        :param arm_q: 7 arm joints [rad], optionally + 2 finger joints [m]; default the ``home`` pose.
        :param held: ``(part, transform)``: also draw unplaced part ``part`` solid, moved rigidly by the
            4x4 world transform ``transform`` from its target pose (identity: at its target; a gripper
            carrying it: the tcp's motion since the grasp pose). Its ghost stays at the target.
        :param camera: a free camera (e.g. from :func:`framing_camera`); default: a view from beyond the
            assembly towards the robot base.
        """
        if self._assembly != assembly:
            self._load(assembly)
        sc = self._scene
        m, d = sc.model, sc.data
        hidx = None
        if held is not None:
            hidx, transform = int(held[0]), np.asarray(held[1], dtype=float)
            if not 0 <= hidx < assembly.num_parts or (state >> hidx) & 1:
                raise ValueError(f"held part {hidx} must be an unplaced part of the assembly")
            if transform.shape != (4, 4):
                raise ValueError(f"held transform must be a 4x4 matrix, got shape {transform.shape}")
        for i in range(assembly.num_parts):
            placed = bool((state >> i) & 1)
            m.geom_rgba[self._solid[i], 3] = self._alpha[self._solid[i]] if placed or i == hidx else 0.0
            m.geom_rgba[self._ghost[i], 3] = 0.0 if placed else self._alpha[self._ghost[i]]
        if m.nkey:
            d.qpos[:] = m.key_qpos[0]
        if arm_q is not None:
            arm_q = np.asarray(arm_q, dtype=float)
            d.qpos[sc.arm_qpos] = arm_q[:7]
            if arm_q.shape[0] >= 9:
                d.qpos[sc.finger_qpos] = arm_q[7:9]
        mujoco.mj_forward(m, d)
        if camera is None:
            camera = self._default_camera(assembly)
        self._renderer.update_scene(d, camera=camera, scene_option=self._option)
        if hidx is not None:
            self._move_geoms(set(self._solid[hidx]), transform)
        return self._renderer.render().copy()

    def _move_geoms(self, geom_ids: set[int], transform: np.ndarray) -> None:
        """Apply a rigid world transform to the visual scene's copies of the given model geoms."""
        R, t = transform[:3, :3], transform[:3, 3]
        scn = self._renderer.scene
        for g in scn.geoms[: scn.ngeom]:
            if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid in geom_ids:
                g.pos[:] = R @ g.pos + t
                g.mat[:] = R @ g.mat

    @staticmethod
    def _default_camera(assembly: Assembly) -> mujoco.MjvCamera:
        cam = mujoco.MjvCamera()
        cx = np.mean([p.x_mm for p in assembly.parts]) / 1000.0
        cy = np.mean([p.y_mm for p in assembly.parts]) / 1000.0
        # Look at the point between the robot base and the assembly, from beyond the assembly, so that
        # both the arm and the parts are in view.
        cam.lookat[:] = [0.7 * cx, 0.7 * cy, 0.12]
        cam.distance = 1.25
        cam.azimuth = float(np.degrees(np.arctan2(cy, cx))) + 200.0
        cam.elevation = -42.0
        return cam

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._assembly = None


def framing_camera(
    points_m: np.ndarray,
    *,
    azimuth_deg: float,
    elevation_deg: float,
    aspect: float,
    fovy_deg: float = 45.0,
    margin: float = 1.1,
) -> mujoco.MjvCamera:
    """A free camera that looks at the centre of the bounding box of ``points_m`` from the direction
    (``azimuth_deg``, ``elevation_deg``) (MuJoCo's free-camera angles [deg]; negative elevation looks
    down), at the smallest distance that keeps every point inside the view, times ``margin``.

    :param points_m: world points (N, 3) [m] that must be in view.
    :param aspect: frame width / height.
    :param fovy_deg: vertical field of view [deg] (MuJoCo's default, kept by the scene templates).
    :param margin: distance factor (> 1 leaves a border).
    """
    pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
    lookat = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    right = np.cross(forward, up)
    rel = pts - lookat
    tan_v = math.tan(math.radians(fovy_deg) / 2)
    tan_h = tan_v * float(aspect)
    depth = rel @ forward  # along the view direction, from the look-at point
    # A point at depth z in front of the camera is in view when |x| <= tan_h z and |y| <= tan_v z, with
    # z = distance + depth.
    need = np.maximum(np.abs(rel @ right) / tan_h, np.abs(rel @ up) / tan_v) - depth
    cam = mujoco.MjvCamera()
    cam.lookat[:] = lookat
    cam.distance = float(max(need.max(), 1e-3) * margin)
    cam.azimuth = float(azimuth_deg)
    cam.elevation = float(elevation_deg)
    return cam


def save_png(path: str | os.PathLike, frame: np.ndarray) -> None:
    """Write an RGB frame to a PNG file (atomically)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    path = os.fspath(path)
    tmp = path + ".tmp.png"
    plt.imsave(tmp, frame)
    os.replace(tmp, path)
