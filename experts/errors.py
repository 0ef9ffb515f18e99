"""The errors of ``experts`` a user can cause and fix, and the exit status of the ``asp-gym`` command for
each (the codes of :mod:`asp_gym.errors` -- 2 a bad argument, 3 an input file, 6 an output path, ... --
apply to everything else):

====  ================================  ==============================================================
code  class                             meaning
====  ================================  ==============================================================
4     :class:`DatasetError`             a dataset directory, manifest or shard that is missing or
                                        corrupt, or does not match a resumed generation's arguments
7     :class:`DatasetLockedError`       another process is generating into the same dataset directory
====  ================================  ==============================================================

Both are :class:`~asp_gym.errors.AspGymError` s (and ``ValueError`` s), so
:func:`asp_gym.errors.exit_code_for` reads the status from their ``exit_code``.
"""

from __future__ import annotations

from asp_gym.errors import AspGymError

__all__ = ["EXIT_DATASET", "EXIT_BUSY", "DatasetError", "DatasetLockedError"]

EXIT_DATASET = 4
"""Exit status for a :class:`DatasetError`."""

EXIT_BUSY = 7
"""Exit status for a :class:`DatasetLockedError`."""


class DatasetError(AspGymError, ValueError):
    """A dataset directory, manifest or shard is missing, corrupt, of an unknown version, or does not
    match the arguments of a resumed generation. The message names the file (and line)."""

    exit_code = EXIT_DATASET


class DatasetLockedError(DatasetError):
    """Another process holds the generation lock of a dataset directory (the message names its pid and
    host), or the lock file cannot be taken."""

    exit_code = EXIT_BUSY
