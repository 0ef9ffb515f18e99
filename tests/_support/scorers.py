"""Real feasibility scorers for wrapper tests, built without agents: the exact checker and simple rules.
Module-level classes, so that a wrapper holding one pickles."""

from __future__ import annotations


class ExactScorer:
    """1.0 when the exact expert finds a complete order for the robot, else 0.0; threshold 0.5; ``explain``
    is :func:`experts.explain_infeasible`. Validity tables are computed with MuJoCo and kept per assembly;
    the checker is dropped when pickling and rebuilt on use."""

    threshold = 0.5

    def __init__(self, robot=None) -> None:
        self.robot = robot
        self._checker = None
        self._tables: dict = {}
        self.calls = 0

    def table(self, assembly):
        t = self._tables.get(assembly)
        if t is None:
            if self._checker is None:
                from asp_gym.sim.checker import PlacementChecker

                self._checker = PlacementChecker(self.robot)
            t = self._tables[assembly] = self._checker.table(assembly)
        return t

    def __call__(self, assembly) -> float:
        import experts

        self.calls += 1
        return 1.0 if experts.solve_table(self.table(assembly)).feasible else 0.0

    def explain(self, assembly):
        import experts

        return experts.explain_infeasible(assembly, robot=self.robot, table=self.table(assembly))

    def __getstate__(self):
        return dict(self.__dict__, _checker=None)


class PartCountScorer:
    """Score = -(number of parts): with ``threshold=-k``, assemblies of at most k parts pass. No
    ``threshold`` attribute and no ``explain`` (the wrapper must be given a threshold)."""

    def __call__(self, assembly) -> float:
        return -float(assembly.num_parts)


class ConstantScorer:
    """The same score for every assembly, with an optional ``threshold`` attribute."""

    def __init__(self, value: float, threshold: float | None = None) -> None:
        self.value = float(value)
        if threshold is not None:
            self.threshold = float(threshold)

    def __call__(self, assembly) -> float:
        return self.value
