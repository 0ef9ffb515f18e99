"""Domain exceptions raised by asp_gym, and the command line's exit status for each class of error.

Every error a user can cause and fix derives from :class:`AspGymError` (and from the built-in class it
refines, ``ValueError`` for a bad value, so ``except ValueError`` keeps working). Its message is one line
that says what is wrong, where, and how to fix it; its :attr:`~AspGymError.exit_code` is the status the
``asp-gym`` command exits with. :func:`exit_code_for` maps any exception to that status:

====  ============================  ==================================================================
code  class                         meaning
====  ============================  ==================================================================
0                                   success
1     anything else                 an internal error (a bug: rerun with ``--debug`` for the traceback)
2     ``ValueError``                a bad argument value (also argparse's usage errors);
      :class:`InvalidRobotError`    an unknown or inconsistent robot
3     :class:`InvalidAssemblyError` an input file (assembly JSON) that is missing, too large, not
      :class:`InputFileError`       UTF-8, malformed or physically impossible
4     (taken by the packages        their own errors: ``experts.errors`` (4 a dataset, 7 a busy
5     built on asp_gym)             dataset directory), ``agents.errors`` (5 a checkpoint)
7
6     :class:`OutputPathError`      an output path that cannot be written (checked before any work)
8     :class:`RenderingUnavailable  no offscreen OpenGL (set ``MUJOCO_GL=egl``)
      Error`
10    ``OSError``                   any other operating-system error (disk full, permission denied)
130   ``KeyboardInterrupt``         interrupted by Ctrl-C (SIGINT); 143 for SIGTERM (:class:`Interrupted`)
====  ============================  ==================================================================

A package built on asp_gym subclasses :class:`AspGymError` with its own :attr:`~AspGymError.exit_code`
(this toolkit's: ``experts.errors``, ``agents.errors``); :func:`exit_code_for` reads that attribute, so
this module needs no list of them.
"""

from __future__ import annotations

import signal

__all__ = [
    "EXIT_OK",
    "EXIT_INTERNAL",
    "EXIT_USAGE",
    "EXIT_INPUT",
    "EXIT_OUTPUT",
    "EXIT_RENDER",
    "EXIT_OS",
    "EXIT_INTERRUPTED",
    "AspGymError",
    "InvalidAssemblyError",
    "InvalidRobotError",
    "InputFileError",
    "OutputPathError",
    "RenderingUnavailableError",
    "Interrupted",
    "exit_code_for",
]

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_INPUT = 3
EXIT_OUTPUT = 6
EXIT_RENDER = 8
EXIT_OS = 10
EXIT_INTERRUPTED = 128 + int(signal.SIGINT)  # 130, the shell's status for a process ended by Ctrl-C


class AspGymError(Exception):
    """Base of the errors a user can cause and fix. The message is one line naming what is wrong, where,
    and how to fix it.

    :cvar exit_code: exit status of the ``asp-gym`` command for this class of error.
    """

    exit_code: int = EXIT_USAGE


class InvalidAssemblyError(AspGymError, ValueError):
    """An assembly specification is malformed or physically impossible.

    The message names the offending part (by its position in the user's input) and field, e.g.
    ``"part 3: field 'yaw_deg': 45 is not a multiple of 90"``.
    """

    exit_code = EXIT_INPUT


class InvalidRobotError(AspGymError, ValueError):
    """A robot specification is inconsistent (missing joint, site or asset), or a robot name is unknown."""

    exit_code = EXIT_USAGE


class InputFileError(AspGymError, ValueError):
    """An input file is missing, a directory, too large, or not UTF-8 text (the message names the file)."""

    exit_code = EXIT_INPUT


class OutputPathError(AspGymError, ValueError):
    """An output path cannot be written: it is a directory, its parent is a file, or it is not writable.
    Raised before any expensive work, so nothing is computed only to be lost."""

    exit_code = EXIT_OUTPUT


class RenderingUnavailableError(AspGymError, RuntimeError):
    """MuJoCo could not create an offscreen OpenGL context (usually: ``MUJOCO_GL`` is not set to ``egl``
    or ``osmesa`` before MuJoCo is imported)."""

    exit_code = EXIT_RENDER


class Interrupted(KeyboardInterrupt):
    """A long operation stopped on SIGINT (Ctrl-C) or SIGTERM, after cleaning up; the message says what was
    kept and how to continue. A ``KeyboardInterrupt``, so ``except Exception`` does not swallow it.

    :param message: the one-line message.
    :param signum: the signal that stopped the operation.
    """

    def __init__(self, message: str, signum: int = int(signal.SIGINT)) -> None:
        super().__init__(message)
        self.signum = int(signum)

    @property
    def exit_code(self) -> int:
        """128 + the signal number (130 for SIGINT, 143 for SIGTERM), as a shell reports a killed process."""
        return 128 + self.signum


def exit_code_for(exc: BaseException) -> int:
    """The ``asp-gym`` exit status for ``exc`` (see the module docstring's table)."""
    code = getattr(exc, "exit_code", None)
    if isinstance(code, int) and isinstance(exc, (AspGymError, Interrupted)):
        return code
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    if isinstance(exc, ValueError):
        return EXIT_USAGE
    if isinstance(exc, OSError):
        return EXIT_OS
    return EXIT_INTERNAL
