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


def test_demo_runs_on_its_thread_setting_and_restores_the_callers(tmp_path, monkeypatch):
    # issue 23: torch's default (one thread per core) waits on busy cores when the machine is shared; the demo
    # runs on DemoConfig.threads (default 1) for the whole run, training included, and gives the setting back
    import torch

    import agents.demo as demo

    seen = []
    monkeypatch.setattr(demo, "_run", lambda cfg, out, train, validity, stream: seen.append(torch.get_num_threads())
                        or {})
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        demo.run_demo(demo.DemoConfig(out=str(tmp_path / "a"), gif=False))
        demo.run_demo(demo.DemoConfig(out=str(tmp_path / "b"), gif=False, threads=None))
        after = torch.get_num_threads()
    finally:
        torch.set_num_threads(before)
    assert seen == [1, 2] and after == 2
    assert demo.DemoConfig().threads == 1


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_demo_threads_must_be_a_positive_integer(bad):
    from agents.demo import DemoConfig

    with pytest.raises(ValueError, match="DemoConfig.threads"):
        DemoConfig(threads=bad)


def test_demo_trains_on_the_demo_thread_setting(tmp_path, monkeypatch):
    import agents.train
    from agents.demo import DemoConfig, _train

    asked = {}

    def spy(records, *, train, validity):
        asked["train"] = train
        raise RuntimeError("stop here")

    monkeypatch.setattr(agents.train, "train_bc", spy)
    for threads, given in ((1, None), (3, agents.train.TrainConfig(num_threads=2, progress=False))):
        with pytest.raises(RuntimeError, match="stop here"):
            _train(DemoConfig(out=str(tmp_path), threads=threads, epochs=2), [], given, False, tmp_path, None)
        assert (asked["train"].num_threads, asked["train"].epochs, asked["train"].patience) == (
            threads, 2, None if given is None else given.patience)
