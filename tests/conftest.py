import os

import pytest

# Offscreen rendering backend; must be set before MuJoCo is imported anywhere.
os.environ.setdefault("MUJOCO_GL", "egl")
# Local Ray clusters on the loopback only: Ray otherwise binds and connects to the machine's own address
# (this variable makes ray.init's node address 127.0.0.1; subprocesses inherit it).
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")


def pytest_configure(config):
    """One torch thread per test process: the suite runs as 2 xdist workers on 2 cores, and tiny ops
    on oversubscribed cores spend most of their time spinning."""
    try:
        import torch
    except ImportError:  # pragma: no cover
        return
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def ray_cluster():
    """One local 2-CPU Ray cluster per test process (starting one takes seconds), for the Ray backend's
    tests; yields its address (for ``--address``). Tasks submitted from this process reuse its workers."""
    import ray

    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="WARNING")
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()
