import os

# Offscreen rendering backend; must be set before MuJoCo is imported anywhere.
os.environ.setdefault("MUJOCO_GL", "egl")


def pytest_configure(config):
    """One torch thread per test process: the suite runs as 2 xdist workers on 2 cores, and tiny ops
    on oversubscribed cores spend most of their time spinning."""
    try:
        import torch
    except ImportError:  # pragma: no cover
        return
    torch.set_num_threads(1)
