"""Checkpoints of trained policies: network weights + config + robot + library versions.

File layout (a ``torch.save`` dict, read back with ``torch.load(..., weights_only=True)`` so loading never
runs pickled code)::

    {"format": "asp_gym.bc", "version": 1,
     "config": NetworkConfig.to_dict(),  # architecture + feature construction
     "state_dict": {...},                # tensors
     "versions": {"torch": ..., "torch_geometric": ..., "asp_gym": ..., "python": ...},
     "meta": {...}}                      # plain data: the robot, search config, training info, ...

``meta["robot"]`` is :func:`robot_to_plain` of the robot the policy was trained for. Checkpoints written
before the network variants were renamed (``"original"``/``"improved"``) load as ``"thesis"`` /
``"relational"`` networks; those without a robot are taken to be for the default robot.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any

import torch

from agents.model import GraphAssemblyNetwork, NetworkConfig

__all__ = ["CHECKPOINT_FORMAT", "CHECKPOINT_VERSION", "save_checkpoint", "load_checkpoint", "library_versions",
           "check_output_file", "robot_to_plain", "robot_from_plain", "same_robot"]

CHECKPOINT_FORMAT = "asp_gym.bc"
CHECKPOINT_VERSION = 1


def library_versions() -> dict[str, str]:
    import numpy
    import torch_geometric

    import asp_gym

    return {
        "torch": str(torch.__version__),
        "torch_geometric": str(torch_geometric.__version__),
        "numpy": str(numpy.__version__),
        "asp_gym": str(getattr(asp_gym, "__version__", "unknown")),
        "python": platform.python_version(),
    }


def check_output_file(path: str | os.PathLike, what: str = "output file") -> Path:
    """Check, before any expensive work, that a file can be written at ``path``.

    :raises ValueError: when ``path`` is an existing directory, or its parent exists and is not a
        directory (the message says what to pass instead).
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path}: is a directory; give the {what} a file name, e.g. {path / 'model.pt'}")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"{path}: cannot create the {what}, {parent} is a file")
            break
    return path


def robot_to_plain(robot) -> dict[str, Any]:
    """``{"name", "base_pos_m", "base_yaw_deg"}`` of a :class:`~asp_gym.sim.RobotSpec` (plain data)."""
    return {"name": robot.name, "base_pos_m": [float(v) for v in robot.base_pos_m],
            "base_yaw_deg": float(robot.base_yaw_deg)}


def robot_from_plain(d: dict[str, Any] | None):
    """The :class:`~asp_gym.sim.RobotSpec` of :func:`robot_to_plain` data (None: the default robot).

    A robot whose recorded base pose differs from the registered one keeps the recorded pose.
    """
    from asp_gym.sim.robot import get_robot

    if not d:
        return get_robot(None)
    spec = get_robot(d["name"])
    pos = tuple(float(v) for v in d.get("base_pos_m", spec.base_pos_m))
    yaw = float(d.get("base_yaw_deg", spec.base_yaw_deg))
    if pos != tuple(spec.base_pos_m) or yaw != spec.base_yaw_deg:
        spec = spec.with_base(pos, yaw)
    return spec


def same_robot(a, b) -> bool:
    """Whether two robot specs are the same robot at the same base pose."""
    return (a.name == b.name and tuple(a.base_pos_m) == tuple(b.base_pos_m)
            and float(a.base_yaw_deg) == float(b.base_yaw_deg))


def save_checkpoint(path: str | os.PathLike, model: GraphAssemblyNetwork, meta: dict[str, Any] | None = None) -> Path:
    """Write ``model`` (weights + config) and ``meta`` to ``path`` (parent directories are created).

    ``meta`` must hold only plain data (dict/list/str/int/float/bool/None, tensors), so that it loads with
    ``weights_only=True``.
    """
    path = check_output_file(path, "checkpoint")
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "config": model.config.to_dict(),
        "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()},
        "versions": library_versions(),
        "meta": meta or {},
    }
    tmp = path.with_name(path.name + ".tmp")
    try:
        torch.save(payload, tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def load_checkpoint(path: str | os.PathLike) -> tuple[GraphAssemblyNetwork, dict[str, Any]]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    :return: ``(model in eval mode, payload without the state dict)``.
    :raises FileNotFoundError: when ``path`` does not exist.
    :raises ValueError: when the file is corrupt, not an ``asp_gym.bc`` checkpoint, of an unsupported
        version, or its weights do not fit its config (the message names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint file")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt, truncated, or holding non-allowlisted objects
        raise ValueError(f"{path}: not a readable {CHECKPOINT_FORMAT} checkpoint ({type(exc).__name__}: {exc})") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        fmt = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise ValueError(f"{path}: not a {CHECKPOINT_FORMAT} checkpoint (format {fmt!r})")
    version = payload.get("version")
    if version != CHECKPOINT_VERSION:
        raise ValueError(f"{path}: unsupported checkpoint version {version!r} (this code reads {CHECKPOINT_VERSION})")
    try:
        config = NetworkConfig.from_dict(payload["config"])
        model = GraphAssemblyNetwork(config)
        model.load_state_dict(payload["state_dict"], strict=True)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise ValueError(f"{path}: incompatible {CHECKPOINT_FORMAT} checkpoint ({type(exc).__name__}: {exc})") from None
    model.eval()
    info = {k: v for k, v in payload.items() if k != "state_dict"}
    return model, info
