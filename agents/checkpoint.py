"""Checkpoints of trained policies: network weights + config + robot + library versions.

File layout (a ``torch.save`` dict, read back with ``torch.load(..., weights_only=True)`` so loading never
runs pickled code)::

    {"format": "asp_gym.bc", "version": 1,
     "config": NetworkConfig.to_dict(),  # architecture + feature construction
     "state_dict": {...},                # tensors
     "versions": {"torch": ..., "torch_geometric": ..., "asp_gym": ..., "python": ...},
     "meta": {...}}                      # plain data: the robot, search config, training info, ...

``meta["robot"]`` is :func:`robot_to_plain` of the robot the policy was trained for; checkpoints without
a robot are taken to be for the default robot.
"""

from __future__ import annotations

import os
import pickle
import platform
import re
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from agents.errors import CheckpointError, CheckpointNotFoundError
from agents.robot_plain import robot_from_plain, robot_to_plain

if TYPE_CHECKING:
    from agents.model import GraphAssemblyNetwork, NetworkConfig
from asp_gym.files import atomic_path
from asp_gym.files import check_output_file as _check_output_file

__all__ = ["CHECKPOINT_FORMAT", "CHECKPOINT_VERSION", "CheckpointError", "CheckpointNotFoundError", "read_payload", "read_plain",
           "save_checkpoint",
           "load_checkpoint", "library_versions", "check_output_file", "robot_to_plain", "robot_from_plain",
           "same_robot"]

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


def check_output_file(path: str | os.PathLike, what: str = "output file", *,
                      inputs: Iterable[str | os.PathLike | None] = ()) -> Path:
    """Check, before any expensive work, that a file can be written at ``path`` (nothing is created): the
    rule of :func:`asp_gym.files.check_output_file`, with every expert dataset directory treated as an
    input, so no checkpoint, scorer or policy file is ever written into a dataset.

    :param path: the output file.
    :param what: what the file is, for messages (e.g. ``"checkpoint"``).
    :param inputs: the files and directories the producing command reads (e.g. its dataset directory and
        the checkpoint it starts from; None entries are skipped).
    :raises OutputPathError: (a ValueError) when ``path`` ends in ``/``, is an existing directory, is an
        input file, lies inside an input directory or an expert dataset directory, an existing ancestor is
        a file, or the directory is not writable (the message says what to pass instead).
    """
    from experts.manifest import enclosing_dataset

    found = enclosing_dataset(os.path.dirname(os.path.abspath(os.path.expanduser(os.fspath(path)))))
    return _check_output_file(path, what, inputs=(*inputs, found))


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
    payload = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "config": model.config.to_dict(),
        "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()},
        "versions": library_versions(),
        "meta": meta or {},
    }
    with atomic_path(path) as tmp:  # a temporary file next to it, replacing it only when complete
        torch.save(payload, tmp)
    return path


def read_plain(path: str | os.PathLike, what: str) -> Any:
    """``torch.load`` of a file of plain data (tensors, numbers, strings, lists, dicts), safely: with
    ``weights_only=True`` nothing in the file runs, and a file that needs more is refused.

    :param path: the file.
    :param what: what the file is, for the message (``"asp_gym.bc checkpoint"``).
    :raises CheckpointError: (a ValueError) one line naming the file and what is wrong with it: empty or
        truncated, not a ``torch.save`` file, or holding pickled objects other than plain data (never
        PyTorch's advice to load it unsafely).
    """
    try:
        with warnings.catch_warnings():  # e.g. "Detected pickle protocol 4": the error below says it all
            warnings.simplefilter("ignore")
            return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt, truncated, or holding non-allowlisted objects
        raise CheckpointError(f"{path}: not a readable {what}: {_load_problem(exc, _head(path))}") from None


def _head(path) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read(2)
    except OSError:
        return b""


def _article(word: str) -> str:
    """'an' before a vowel sound ("an RL policy", "an asp_gym.bc checkpoint"), else 'a'."""
    return "an" if word[:1].lower() in "aeio" or word.startswith(("RL", "MLP")) else "a"


def _load_problem(exc: Exception, head: bytes = b"") -> str:
    """What is wrong with a file ``torch.load(weights_only=True)`` refused, in the user's terms."""
    text = str(exc)
    if "Unsupported operand" in text and not head.startswith(b"\x80"):  # no zip archive, no pickle header
        return "not a torch.save file (its bytes are no archive or pickle; is this the right file?)"
    if isinstance(exc, pickle.UnpicklingError) or "weights_only" in text or "Weights only" in text:
        found = re.search(r"Unsupported global: GLOBAL ([\w.]+)", text)
        obj = f" ({found.group(1)})" if found else ""
        return (f"it holds pickled objects{obj} other than tensors and plain data, which a checkpoint never "
                "does; refused without running them (write the file with this package's save())")
    if isinstance(exc, EOFError) or not text.strip():
        return "the file is empty or truncated (rewrite it, or copy it again)"
    if "central directory" in text or "PytorchStreamReader" in text or "zip archive" in text:
        return "the file is truncated or corrupt (not a complete torch.save archive; rewrite or copy it again)"
    return f"not a torch.save file of plain data ({type(exc).__name__}: {_first_line(exc)})"


def read_payload(path: str | os.PathLike, fmt: str, version: int, what: str,
                 hints: dict[str, str] | None = None) -> dict[str, Any]:
    """Read a ``torch.save`` dict of plain data safely (``weights_only=True``: nothing in the file runs) and
    check its ``format`` and ``version`` fields; shared by every checkpoint kind of the package.

    :param path: the file.
    :param fmt: the expected ``format`` field (e.g. ``"asp_gym.bc"``).
    :param version: the expected ``version`` field.
    :param what: what the file is, for messages (``"checkpoint"``, ``"feasibility scorer"``).
    :param hints: ``{other format: advice}`` appended when the file is of another known format.
    :raises CheckpointNotFoundError: (a FileNotFoundError) when ``path`` does not exist.
    :raises CheckpointError: (a ValueError) when it is a directory, unreadable, or of another format or
        version (the message names the file).
    """
    path = Path(path)
    if path.is_dir():
        raise CheckpointError(f"{path}: is a directory, not {_article(what)} {what} file")
    if not path.is_file():
        raise CheckpointNotFoundError(f"{path}: no such {what} file")
    payload = read_plain(path, f"{fmt} {what}")
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        got = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        hint = (hints or {}).get(got, "") if isinstance(got, str) else ""
        raise CheckpointError(f"{path}: not {_article(fmt)} {fmt} {what} (format {_short(got)}){hint}")
    got_version = payload.get("version")
    if type(got_version) is not int or got_version != version:
        raise CheckpointError(f"{path}: unsupported {what} version {_short(got_version)} (this code reads "
                              f"{version})")
    return payload


def load_checkpoint(path: str | os.PathLike) -> tuple[GraphAssemblyNetwork, dict[str, Any]]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    :return: ``(model in eval mode, payload without the state dict)``.
    :raises CheckpointNotFoundError: (a FileNotFoundError) when ``path`` does not exist.
    :raises CheckpointError: (a ValueError) when the file is a directory, corrupt, not an ``asp_gym.bc``
        checkpoint, of an unsupported version, or its weights do not fit its config (the message names
        the file). Nothing in the file is executed (``weights_only=True``).
    """
    path = Path(path)
    payload = read_payload(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, "checkpoint")
    meta = payload.get("meta", {})
    if meta is None:
        meta = payload["meta"] = {}
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path}: field 'meta': a {type(meta).__name__}, expected a dict")
    for key in ("policy", "search", "robot", "validity_model", "train_info"):
        if meta.get(key) is not None and not isinstance(meta[key], dict):
            raise CheckpointError(f"{path}: field 'meta.{key}': a {type(meta[key]).__name__}, expected a dict")
    policy = meta.get("policy") or {}
    for key, typ in (("mode", str), ("use_action_mask", bool)):
        if key in policy and not isinstance(policy[key], typ):
            raise CheckpointError(f"{path}: field 'meta.policy.{key}': {_short(policy[key])} is not a {typ.__name__}")
    try:
        from agents.model import GraphAssemblyNetwork, NetworkConfig  # on use: PyG takes seconds to import

        config = NetworkConfig.from_dict(payload["config"])
        state = payload["state_dict"]
        if not isinstance(state, dict):
            raise TypeError(f"state_dict is a {type(state).__name__}, not a dict")
        _check_shapes(config, state)  # before building: a hostile config cannot make a huge model
        model = GraphAssemblyNetwork(config)
        model.load_state_dict(state, strict=True)
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError, IndexError, OverflowError) as exc:
        raise CheckpointError(f"{path}: incompatible {CHECKPOINT_FORMAT} checkpoint ({type(exc).__name__}: "
                              f"{_first_line(exc)})") from None
    model.eval()
    info = {k: v for k, v in payload.items() if k != "state_dict"}
    return model, info


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0][:300] if lines else type(exc).__name__


def _check_shapes(config: NetworkConfig, state: dict) -> None:
    """Raise ValueError unless ``state`` holds exactly the tensors, of the shapes, of a network built from
    ``config``; the network is built on the ``meta`` device (shapes only, no memory)."""
    for key, value in config.to_dict().items():  # every block or layer has a weight: cheap bound first
        if (key.endswith("_blocks") or key.endswith("_layers")) and isinstance(value, int) and value > len(state):
            raise ValueError(f"the config asks for {value} {key} but the file holds only {len(state)} tensors")
    with torch.device("meta"):
        from agents.model import GraphAssemblyNetwork

        skeleton = GraphAssemblyNetwork(config)
    want = {k: tuple(v.shape) for k, v in skeleton.state_dict().items()}
    have = {k: tuple(v.shape) if isinstance(v, torch.Tensor) else type(v).__name__ for k, v in state.items()}
    if want != have:
        key = next(k for k in sorted(set(want) | set(have)) if want.get(k) != have.get(k))
        raise ValueError(f"the weights do not fit the config: {key!r} is {have.get(key, 'missing')} in the file, "
                         f"{want.get(key, 'not in the network')} in a network of this config")
