"""Wrappers of ``AssemblySeq-v0``.

* :class:`FeasibilityFilter` -- scores each episode's assembly at reset with any callable
  ``assembly -> float`` and rejects the ones predicted infeasible (resample another, or end the episode
  at once), with counters.
"""

from __future__ import annotations

from asp_gym.wrappers.feasibility_filter import REJECT_MODES, FeasibilityFilter

__all__ = ["FeasibilityFilter", "REJECT_MODES"]
