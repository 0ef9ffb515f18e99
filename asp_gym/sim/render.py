"""Offscreen rendering of an assembly scene (``MUJOCO_GL=egl``): placed parts solid, pending parts as
ghosts, the arm at a given configuration, optionally one part carried by the gripper. A 3D assembly
(``assembly.level == "frames3d"``) is drawn by :mod:`asp_gym.sim.render3d`: its parts at their world boxes,
held parts and their holders marked, an oblique default camera; the flat level's frames are unchanged.

Two hazards are handled here rather than left to hang or crash:

* No offscreen OpenGL backend (``MUJOCO_GL`` unset on a machine without a display): creating a renderer
  raises :class:`~asp_gym.errors.RenderingUnavailableError` saying to set ``MUJOCO_GL=egl``;
  :func:`require_offscreen_gl` checks for it up front, before expensive work.
* A process forked from one that has already rendered (the default ``fork`` start of
  ``gym.make_vec(..., vectorization_mode="async")`` or of a ``multiprocessing`` pool): Mesa's EGL keeps
  worker threads that do not survive ``fork``, so a GL context made in the child waits for them forever.
  A :class:`SceneRenderer` in such a process detects the inherited GL state (an ``os.register_at_fork``
  hook) and renders in a fresh interpreter instead (one helper process per renderer, started on the first
  frame and fed over a socket), so the frames are the same and nothing hangs.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from asp_gym.assembly import Assembly
from asp_gym.errors import RenderingUnavailableError
from asp_gym.sim.robot import RobotSpec, get_robot
from asp_gym.sim.scene import build_scene, scene_template
from asp_gym.sim.view import framing_camera

__all__ = ["SceneRenderer", "framing_camera", "save_png", "require_offscreen_gl", "MAX_FRAME_PX"]

MAX_FRAME_PX = (960, 1280)
"""Largest frame (height, width) [px]: the scene templates' offscreen buffer."""

_GL_PID: int | None = None  # pid of the process in which this module created a GL context
_FORKED_AFTER_GL = False  # this process was forked from one that had created a GL context


def _after_fork_in_child() -> None:
    global _FORKED_AFTER_GL
    egl = sys.modules.get("mujoco.egl")
    if _GL_PID is not None or (egl is not None and getattr(egl, "EGL_DISPLAY", None) is not None):
        _FORKED_AFTER_GL = True


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _gl_backend() -> str:
    """The ``MUJOCO_GL`` value MuJoCo was imported with ('' = its default, GLFW)."""
    try:
        from mujoco.rendering.classic import gl_context

        return str(getattr(gl_context, "_MUJOCO_GL", os.environ.get("MUJOCO_GL", ""))).lower().strip()
    except ImportError:  # pragma: no cover - other MuJoCo layouts
        return os.environ.get("MUJOCO_GL", "").lower().strip()


_FIX = ("set MUJOCO_GL=egl (or osmesa) in the environment before Python starts, e.g. "
        "`MUJOCO_GL=egl asp-gym render ...` or `export MUJOCO_GL=egl`")


def require_offscreen_gl() -> None:
    """Check, before expensive work, that MuJoCo was imported with an offscreen backend it can use.

    :raises RenderingUnavailableError: when rendering is disabled (``MUJOCO_GL=disable``) or MuJoCo uses
        its default window-system backend (``MUJOCO_GL`` unset) on Linux with no ``DISPLAY``.
    """
    backend = _gl_backend()
    if backend in ("disable", "disabled", "off", "false", "0"):
        raise RenderingUnavailableError(f"rendering is disabled (MUJOCO_GL={backend!r}); {_FIX}")
    headless = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if sys.platform.startswith("linux") and backend in ("", "glfw", "glx", "enable", "enabled", "on", "true", "1") \
            and headless:
        shown = "unset" if "MUJOCO_GL" not in os.environ else f"{os.environ['MUJOCO_GL']!r}"
        raise RenderingUnavailableError(f"offscreen rendering needs an OpenGL backend: MUJOCO_GL is {shown} and "
                                        f"there is no display; {_FIX}")


def _check_frame_size(height: Any, width: Any) -> tuple[int, int]:
    h, w = MAX_FRAME_PX
    try:
        hh, ww = int(height), int(width)
    except (TypeError, ValueError):
        raise ValueError(f"frame size {width!r}x{height!r} px must be integers") from None
    if isinstance(height, bool) or isinstance(width, bool) or hh != height or ww != width \
            or not (1 <= hh <= h and 1 <= ww <= w):
        raise ValueError(f"frame size {width}x{height} px (width x height) must be within 1x1 .. {w}x{h}")
    return hh, ww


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
        self.height, self.width = _check_frame_size(height, width)
        self.antialias = bool(antialias)
        self._sites = bool(sites)
        self._remote: _RenderProcess | None = None
        self._pid = os.getpid()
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
        self._frame = None  # a 3D assembly's render3d.FrameView (None: a flat assembly)

    def _load(self, assembly: Assembly) -> None:
        if self._renderer is not None:
            self._renderer.close()
        if self._template is None:
            self._template = scene_template(self.robot, held=[], visual=True)
        self._frame = None
        if getattr(assembly, "level", "flat") == "frames3d":
            from asp_gym.sim.render3d import FrameView

            self._frame = FrameView(self._template, assembly)
            self._scene, self._solid, self._ghost = self._frame.scene, self._frame.geoms.solid, self._frame.geoms.ghost
        else:
            self._scene = build_scene(self._template, assembly, ghosts=True)
            m = self._scene.model
            self._solid = {i: [] for i in range(assembly.num_parts)}
            self._ghost = {i: [] for i in range(assembly.num_parts)}
            for g in range(m.ngeom):
                name = m.geom(g).name
                if name.startswith("part") and ("_vis" in name or "_ghost" in name):
                    i = int(name[4:].split("_")[0])
                    (self._ghost if "_ghost" in name else self._solid)[i].append(g)
        m = self._scene.model
        self._alpha = m.geom_rgba[:, 3].copy()
        if not self.antialias:
            m.vis.quality.offsamples = 0
        self._renderer = _new_mujoco_renderer(m, self.height, self.width)
        self._pid = os.getpid()
        self._assembly = assembly

    def render(
        self,
        assembly: Assembly,
        state: int,
        arm_q: np.ndarray | None = None,
        *,
        held: tuple[int, np.ndarray] | None = None,
        camera: mujoco.MjvCamera | None = None,
        stability: Any = None,
        colors: Mapping[int, tuple[float, float, float, float]] | None = None,
    ) -> np.ndarray:
        """An RGB frame (H, W, 3) uint8 of ``assembly`` in ``state`` with the arm at ``arm_q``.

        :param assembly: the assembly (its scene model is compiled on first use and kept), flat or 3D.
        :param state: bitmask of placed parts (drawn solid; the others are drawn as ghosts).
        :param arm_q: 7 arm joints [rad], optionally + 2 finger joints [m]; default the ``home`` pose (3D:
            :func:`asp_gym.sim.highlight.parked_arm`).
        :param held: ``(part, transform)``: also draw unplaced part ``part`` solid, moved rigidly by the
            4x4 world transform ``transform`` from its target pose (identity: at its target; a gripper
            carrying it: the tcp's motion since the grasp pose). Its ghost stays at the target.
        :param camera: a free camera (e.g. from :func:`framing_camera`); default: a view from beyond the
            assembly towards the robot base (3D: :func:`asp_gym.sim.render3d.frames_camera`).
        :param stability, colors: 3D only, see :meth:`asp_gym.sim.render3d.FrameView.paint`.
        :raises RenderingUnavailableError: when no offscreen OpenGL context can be created.
        """
        if (stability is not None or colors) and getattr(assembly, "level", "flat") != "frames3d":
            raise ValueError("stability= and colors= are for 3D assemblies (level 'frames3d'); recolour a flat "
                             "assembly's parts with asp_gym.sim.highlight.render_highlight")
        if self._renderer is not None and self._pid != os.getpid():  # this object was forked with its context
            self._renderer, self._assembly = None, None  # the parent's: never touch it here (not even close)
        if self._remote is not None and self._remote.owner != os.getpid():  # the parent's helper, likewise
            self._remote = None
        if self._remote is not None or (_FORKED_AFTER_GL and self._renderer is None):
            if self._remote is None:
                self._remote = _RenderProcess(self.robot, self.height, self.width, self.antialias, self._sites)
            return self._remote.render(assembly, state, arm_q, held=held, camera=camera, stability=stability,
                                       colors=colors)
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
        if self._frame is not None:
            arm_q = self._frame.paint(state, stability, carried=hidx, colors=colors, arm_q=arm_q)
        else:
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
            camera = self._default_camera(assembly) if self._frame is None else self._frame.camera(self.width / self.height)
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
        if self._renderer is not None and self._pid == os.getpid():
            self._renderer.close()
        self._renderer = None
        if self._remote is not None:
            self._remote.close()
            self._remote = None
        self._assembly = None


def _new_mujoco_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """A ``mujoco.Renderer``; a failure to create its GL context becomes a RenderingUnavailableError."""
    global _GL_PID
    with warnings.catch_warnings(record=True) as caught:  # GLFW warns before it fails
        warnings.simplefilter("always")
        try:
            r = mujoco.Renderer(model, height, width)
        except ValueError:
            raise
        except Exception as exc:  # FatalError, ImportError or RuntimeError from the GL backend
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise RenderingUnavailableError(
                f"cannot create an offscreen OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL', 'unset')}: "
                f"{type(exc).__name__}: {first}); {_FIX}") from None
    for w in caught:  # a context was made after all: pass the backend's warnings on
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    _GL_PID = os.getpid()
    return r


# ------------------------------------------------------------------------------------ render process
def _camera_to_plain(camera: mujoco.MjvCamera | None) -> dict[str, Any] | None:
    if camera is None:
        return None
    return {"type": int(camera.type), "fixedcamid": int(camera.fixedcamid), "trackbodyid": int(camera.trackbodyid),
            "lookat": [float(v) for v in camera.lookat], "distance": float(camera.distance),
            "azimuth": float(camera.azimuth), "elevation": float(camera.elevation),
            "orthographic": int(camera.orthographic)}


def _camera_from_plain(d: dict[str, Any] | None) -> mujoco.MjvCamera | None:
    if d is None:
        return None
    cam = mujoco.MjvCamera()
    cam.type, cam.fixedcamid, cam.trackbodyid = d["type"], d["fixedcamid"], d["trackbodyid"]
    cam.lookat[:] = d["lookat"]
    cam.distance, cam.azimuth, cam.elevation = d["distance"], d["azimuth"], d["elevation"]
    cam.orthographic = d["orthographic"]
    return cam


_SERVER = "import sys; from asp_gym.sim.render import _serve; _serve(int(sys.argv[1]))"


class _RenderProcess:
    """A :class:`SceneRenderer` in a fresh Python interpreter (no inherited GL state), driven over a socket.

    Used by a SceneRenderer in a process forked after GL was initialised, where a local GL context would
    hang. The helper exits when the socket closes (this object is closed or its process ends).
    """

    def __init__(self, robot: RobotSpec, height: int, width: int, antialias: bool, sites: bool) -> None:
        import socket
        import subprocess
        from multiprocessing.connection import Connection

        self.owner = os.getpid()
        ours, theirs = socket.socketpair()
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[2])  # the directory holding the asp_gym package
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        try:
            self._proc = subprocess.Popen([sys.executable, "-c", _SERVER, str(theirs.fileno())],
                                          pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, env=env)
        finally:
            theirs.close()
        self._conn = Connection(ours.detach())
        self._call("open", robot, height, width, antialias, sites)

    def _call(self, op: str, *args: Any) -> Any:
        try:
            self._conn.send((op, args))
            status, value = self._conn.recv()
        except (EOFError, OSError):
            code = self._proc.poll()
            raise RenderingUnavailableError(f"the rendering helper process ended (exit status {code}); "
                                            f"{_FIX}") from None
        if status == "error":
            raise value
        return value

    def render(self, assembly: Assembly, state: int, arm_q: np.ndarray | None, *,
               held: tuple[int, np.ndarray] | None, camera: mujoco.MjvCamera | None, stability: Any = None,
               colors: Mapping[int, tuple[float, float, float, float]] | None = None) -> np.ndarray:
        return self._call("render", assembly, int(state), None if arm_q is None else np.asarray(arm_q, float),
                          held, _camera_to_plain(camera), stability, None if colors is None else dict(colors))

    def close(self) -> None:
        if self.owner != os.getpid():  # inherited by fork: the helper belongs to the parent
            return
        try:
            self._conn.close()
        finally:
            try:
                self._proc.wait(timeout=10)
            except Exception:  # pragma: no cover - a helper that does not exit on EOF
                self._proc.kill()
                self._proc.wait()


def _serve(fd: int) -> None:
    """The rendering helper's loop: ``("open", args)`` creates the SceneRenderer, ``("render", args)``
    returns a frame; ends on EOF."""
    import pickle
    from multiprocessing.connection import Connection

    conn = Connection(fd)
    renderer: SceneRenderer | None = None
    while True:
        try:
            op, args = conn.recv()
        except (EOFError, OSError):
            break
        try:
            if op == "open":
                robot, height, width, antialias, sites = args
                renderer = SceneRenderer(robot, height, width, antialias=antialias, sites=sites)
                reply: tuple[str, Any] = ("ok", None)
            else:
                assembly, state, arm_q, held, cam, stability, colors = args
                reply = ("ok", renderer.render(assembly, state, arm_q, held=held, camera=_camera_from_plain(cam),
                                               stability=stability, colors=colors))
        except Exception as exc:
            try:
                pickle.dumps(exc)
                reply = ("error", exc)
            except Exception:
                reply = ("error", RuntimeError(f"{type(exc).__name__}: {exc}"))
        conn.send(reply)
    if renderer is not None:
        renderer.close()


def save_png(path: str | os.PathLike, frame: np.ndarray) -> None:
    """Write an RGB frame (H, W, 3) uint8 to a PNG file, atomically (missing parent directories are
    created; on failure nothing is left behind). The path is checked first
    (:func:`asp_gym.files.check_output_file`: e.g. not a directory, not ending in ``/``)."""
    from PIL import Image

    from asp_gym.files import atomic_path, check_output_file

    check_output_file(path, "image")

    image = Image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8))
    with atomic_path(path) as tmp:
        image.save(tmp, format="PNG")
