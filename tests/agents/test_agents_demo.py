"""The demo (agents/demo.py): checks before work, and no environment variable set behind the user's back."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from asp_gym.errors import EXIT_RENDER

ROOT = Path(__file__).resolve().parents[2]

NO_GL_DEMO = r"""
import os
import sys

from agents.cli import main

code = main(["demo", "--out", sys.argv[1], "--num-assemblies", "10", "--epochs", "1", "--no-progress"])
print(code, os.environ.get("MUJOCO_GL", "unset"))
"""


@pytest.mark.slow
def test_demo_without_offscreen_gl_stops_before_any_work(tmp_path):
    # issue 18: run_demo set MUJOCO_GL itself, after MuJoCo was imported (too late to matter), and only the
    # GIF at the very end found that it could not render; now it says so before generating anything
    env = {k: v for k, v in os.environ.items()
           if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(ROOT)
    out = tmp_path / "demo"
    res = subprocess.run([sys.executable, "-c", NO_GL_DEMO, str(out)], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.split() == [str(EXIT_RENDER), "unset"]  # the library set no environment variable
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("asp-gym demo: error: offscreen rendering needs an OpenGL "
                                               "backend: MUJOCO_GL is unset"), res.stderr
    assert not out.exists()  # nothing generated, nothing trained
