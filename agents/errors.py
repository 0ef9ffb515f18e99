"""The errors of ``agents`` a user can cause and fix, and the exit status of the ``asp-gym`` command for
each (the codes of :mod:`asp_gym.errors` and :mod:`experts.errors` apply to everything else):

====  ==================================  ============================================================
code  class                               meaning
====  ==================================  ============================================================
5     :class:`CheckpointError`            a checkpoint that is corrupt, not an ``asp_gym.bc``
                                          checkpoint, of an unsupported version, or whose weights do
                                          not fit its config
5     :class:`CheckpointNotFoundError`    no checkpoint file at the given path
====  ==================================  ============================================================

Both are :class:`~asp_gym.errors.AspGymError` s, so :func:`asp_gym.errors.exit_code_for` reads the
status from their ``exit_code``.
"""

from __future__ import annotations

from asp_gym.errors import AspGymError

__all__ = ["EXIT_CHECKPOINT", "CheckpointError", "CheckpointNotFoundError"]

EXIT_CHECKPOINT = 5
"""Exit status for a :class:`CheckpointError`."""


class CheckpointError(AspGymError, ValueError):
    """A checkpoint file is corrupt, not an ``asp_gym.bc`` checkpoint, of an unsupported version, or its
    weights do not fit its config (the message names the file)."""

    exit_code = EXIT_CHECKPOINT


class CheckpointNotFoundError(CheckpointError, FileNotFoundError):
    """No checkpoint file at the given path (also a ``FileNotFoundError``)."""
