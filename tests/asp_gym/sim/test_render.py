"""Offscreen rendering hazards (issue 10): a forked process after the parent rendered, and no MUJOCO_GL.

Both run real MuJoCo rendering in a subprocess: the first because the defect is a hang (the subprocess runs
in its own session and is killed with its workers on a timeout), the second because ``MUJOCO_GL`` is read
when MuJoCo is imported.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import t_joint_with_bracket

from asp_gym.errors import EXIT_RENDER
from asp_gym.sim.render import SceneRenderer

ROOT = Path(__file__).resolve().parents[3]

FORKED_VECTOR_ENV = r"""
import gymnasium as gym
import numpy as np

import asp_gym  # noqa: F401


def main():
    single = gym.make("AssemblySeq-v0", render_mode="rgb_array", render_size=(72, 96))
    expected = []
    for seed in (0, 1):
        single.reset(seed=seed)
        expected.append(single.render())  # this process now holds an EGL context
    vec = gym.make_vec("AssemblySeq-v0", num_envs=2, vectorization_mode="async", render_mode="rgb_array",
                       render_size=(72, 96))  # the default start method: fork
    vec.reset(seed=[0, 1])
    frames = vec.render()
    vec.step(np.array([0, 0]))
    vec.close()
    assert len(frames) == 2 and all(np.array_equal(f, e) for f, e in zip(frames, expected, strict=True))
    print("same frames")


if __name__ == "__main__":
    main()
"""


def _run(script: str, env: dict[str, str], timeout: float, *args: str) -> subprocess.CompletedProcess:
    proc = subprocess.Popen([sys.executable, "-c", script, *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # the script and the vector env's workers
        proc.communicate()
        pytest.fail(f"hung for {timeout} s")
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.mark.slow
def test_async_vector_env_renders_after_the_parent_rendered():
    # issue 10: with the default fork start, the workers inherited the parent's EGL state and render() hung
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(ROOT))
    res = _run(FORKED_VECTOR_ENV, env, 240)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.strip() == "same frames"


NO_GL = r"""
import sys

import gymnasium as gym

import asp_gym  # noqa: F401
from asp_gym.cli import main
from asp_gym.errors import RenderingUnavailableError

code = main(["render", sys.argv[1], "--out", sys.argv[2]])
env = gym.make("AssemblySeq-v0", render_mode="rgb_array", render_size=(48, 64))
env.reset(seed=0)
try:
    env.render()
except RenderingUnavailableError as exc:
    print(f"{code}|{exc}")
"""


@pytest.mark.slow
def test_rendering_without_mujoco_gl_says_to_set_it(tmp_path):
    # issue 10: without MUJOCO_GL, rendering ended in a MuJoCo FatalError or a PyOpenGL traceback
    src = tmp_path / "a.json"
    src.write_text(t_joint_with_bracket().to_json())
    env = {k: v for k, v in os.environ.items()
           if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(ROOT)
    res = _run(NO_GL, env, 120, str(src), str(tmp_path / "a.png"))
    assert res.returncode == 0, res.stderr[-3000:]
    code, message = res.stdout.strip().split("|", 1)
    assert int(code) == EXIT_RENDER
    err = res.stderr.strip().splitlines()
    assert err == ["asp-gym render: error: offscreen rendering needs an OpenGL backend: MUJOCO_GL is unset and there "
                   "is no display; set MUJOCO_GL=egl (or osmesa) in the environment before Python starts, e.g. "
                   "`MUJOCO_GL=egl asp-gym render ...` or `export MUJOCO_GL=egl`"]
    assert message.startswith("cannot create an offscreen OpenGL context (MUJOCO_GL=unset: ")
    assert "set MUJOCO_GL=egl" in message and "\n" not in message
    assert not (tmp_path / "a.png").exists()


@pytest.mark.parametrize(("height", "width"), [(0, 64), (48, 5000), (48.5, 64), (True, 64)])
def test_frame_size_is_checked_on_construction(height, width):
    with pytest.raises(ValueError, match="frame size"):
        SceneRenderer(None, height=height, width=width)
