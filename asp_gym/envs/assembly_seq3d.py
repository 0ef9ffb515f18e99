"""``AssemblySeq3D-v0``: place the parts of a 3D aluminium frame one at a time, under gravity, with a holder."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from asp_gym.assembly import MAX_ASSEMBLY_PARTS
from asp_gym.assembly3d import Assembly3D
from asp_gym.checks import check_int
from asp_gym.core import FailureReason, parts_from_state
from asp_gym.core3d import FramesValidityTable
from asp_gym.envs.assembly_seq import AssemblySeqEnv, AssemblySource
from asp_gym.envs.observation3d import ObservationLayout3D
from asp_gym.sim.robot import RobotSpec

__all__ = ["AssemblySeq3DEnv"]

_DETAIL_KEYS = {
    FailureReason.BLOCKED: "blocking_parts",
    FailureReason.HOLDER_BLOCKS: "blocking_holders",
    FailureReason.UNSTABLE: "held_parts",
    FailureReason.OVER_HOLD_BUDGET: "held_parts",
}


class AssemblySeq3DEnv(AssemblySeqEnv):
    """
    ## Description
    Robotic Assembly Sequence Planning on 3D aluminium frames (the ``frames3d`` level, issue 20; the
    thesis's outlook, Sec. 7.2). An assembly (:class:`asp_gym.assembly3d.Assembly3D`) is a frame of
    standing posts, beams, stacked profiles and angle brackets, each part in any of the 24 axis-aligned
    orientations, on a table in front of a 7-DoF KUKA LBR iiwa-class arm with a parallel gripper. Starting
    with nothing placed, the agent picks which part the robot places next. Validity depends on the whole
    placed set, through gravity: after a placement every placed cluster (parts bolted together by brackets)
    either stands (its centre of mass is over the support polygon of its contacts with the table and with
    placed parts outside it) or is held by a holder (a second gripper or a clamp from above), and at most
    ``hold_budget`` clusters may be held at a time. The holder occupies space: a motion through it is
    blocked. The per-(part, grasp variant) facts (a top-down or horizontal slide-in grasp; the full motion:
    transit from home, approach, release with the fingers opening, retreat; self-collision on) are
    computed in MuJoCo once per assembly (:class:`asp_gym.sim.checker3d.FramesChecker`); steps use the pure
    core :class:`asp_gym.core3d.FramesValidityTable`, shared with the expert and the planners:

        valid(a, S) = a not in S
                      and (grounded[a] or neighbours[a] & S)
                      and exists k: reachable[a, k] and (blocked_by[a, k] & S) == 0
                                    and (holder_blocked[a, k] & holder_parts(S)) == 0
                      and num_held(S | a) <= hold_budget
                      and (S | a != full or num_held(S | a) == 0)        # the finished frame stands by itself

    ``grounded[a]``: the part touches the table and is not a bracket; ``holder_parts(S)``, ``num_held(S)``:
    the stability rule of :mod:`asp_gym.stability` (clusters by bracket joins, centre of mass in the
    support hull with a 0.5 mm margin; a held cluster is gripped at its heaviest member off the table).
    Some assemblies are infeasible: no order completes them.

    ## Action Space
    ``Discrete(max_parts)``: action ``i`` places part ``i`` (canonical numbering of
    :class:`~asp_gym.assembly3d.Assembly3D`: by the plan distance from the robot base, then z). Indices
    ``>= assembly.num_parts`` are padding. Actions are checked as in ``AssemblySeq-v0``.

    ## Observation Space
    A ``Dict`` of padded arrays holding the 3D assembly graph (:mod:`asp_gym.graph3d`) at the current state
    (``P = max_parts``, ``M = 6 * max_parts`` surface slots: six faces per part, in the order +z, +y, +x,
    -y, -x, -z). All lengths are in metres [m].

    | key                    | shape    | dtype   | content                                                    |
    |------------------------|----------|---------|------------------------------------------------------------|
    | ``part_features``      | (P, 3)   | float32 | ``[assembled-flag, part-type (0-4), part-id]``              |
    | ``part_mask``          | (P,)     | int8    | 1 for real parts                                           |
    | ``part_pose``          | (P, 12)  | float32 | bounding-box centre ``[x, y, z]`` [m] and rotation matrix   |
    |                        |          |         | (row-major) of each part in the robot base frame            |
    | ``part_status``        | (P, 2)   | int8    | ``[stable, held]`` in the current state (0 for unplaced)    |
    | ``surface_features``   | (M, 2)   | float32 | ``[surface-type, surface-id]``                             |
    | ``surface_mask``       | (M,)     | int8    | 1 for real surfaces                                        |
    | ``surface_part``       | (M,)     | int64   | index of the part owning each surface (0 on padding)        |
    | ``surface_relation``   | (M, M)   | float32 | 1 same part, -1 orthogonal, parallel distance [m], 0 self   |
    | ``surface_relation_axis`` | (M, M) | int8   | 1 / 2 / 3: parallel pair with normals along x / y / z; 0    |
    | ``part_workspace``     | (P, 3)   | float32 | only with ``workspace_features=True``: ``[radius, x, y]`` [m]|

    A placed part is *stable* when its cluster stands and *held* when its cluster is held.

    ## Starting State
    Nothing placed. The assembly comes from ``options["assembly"]`` if given, else from the episode source,
    as in ``AssemblySeq-v0``: a sequence of :class:`~asp_gym.assembly3d.Assembly3D` or of records with
    ``.assembly`` and ``.table`` (a :class:`~asp_gym.core3d.FramesValidityTable`, e.g. a frames3d expert
    dataset), a sampler ``sampler(np_random) -> Assembly3D``, a path of an assembly JSON file (schema
    version 2), or by default a seeded :class:`asp_gym.generator3d.FrameGenerator` of
    ``min_parts``..``max_parts`` parts; ``pool_size=N`` builds N generated assemblies and their tables up
    front. A carried table with another hold budget runs with the env's (``table.with_hold_budget``).

    ## Rewards
    As ``AssemblySeq-v0``: ``reward_step`` (0), ``reward_success`` (+1), ``reward_failure`` (-1).

    ## Episode End
    Terminates on success, on an invalid action (never an exception), or when a valid placement leaves a
    dead end. Truncation only from the registered ``TimeLimit`` (``max_episode_steps=24``).

    ## Information
    The keys of ``AssemblySeq-v0`` (``action_mask``, ``is_success``, ``failure``, ``failure_detail``,
    ``placed``, ``num_parts``, ``assembly``, ``robot``) and ``held``: the held parts of the current state
    (sorted). ``failure`` is None or one of ``"dead_end"``, ``"already_placed"``, ``"not_a_part"``,
    ``"unreachable"``, ``"unsupported"``, ``"blocked"``, ``"holder_blocks"``, ``"over_hold_budget"``,
    ``"unstable"`` (:meth:`asp_gym.core3d.FramesValidityTable.reason`); ``failure_detail`` names the
    culprits: ``{"blocking_parts": [...]}`` (blocked: the placed parts in the way),
    ``{"blocking_holders": [...]}`` (holder_blocks: the gripped parts whose holders are in the way),
    ``{"held_parts": [...]}`` (over_hold_budget / unstable: the parts of the clusters that would be held),
    ``{"remaining": [...]}`` (dead_end).

    ## Arguments
    Those of ``AssemblySeq-v0`` (:class:`asp_gym.envs.AssemblySeqEnv`), with ``max_parts=15`` by default
    (the generator's 3 to 15 parts), and:

    :param hold_budget: how many clusters may be held at a time (0: every placed cluster must stand).

    ``geometry_features`` is not available on this level (``part_pose``, ``surface_relation`` and
    ``surface_relation_axis`` carry the 3D geometry). ``render_mode="ansi"`` lists the parts with their
    flags; ``"rgb_array"`` renders through :class:`asp_gym.sim.render.SceneRenderer` (the 3D frame, the held
    parts and their holders marked, the arm at its last placement's final configuration).

    ## Version History
    * v0: initial version (session 9).
    """

    level = "frames3d"
    _assembly_class = Assembly3D

    def __init__(
        self,
        min_parts: int = 3,
        max_parts: int = 15,
        assemblies: AssemblySource = None,
        robot: RobotSpec | str | None = None,
        render_mode: str | None = None,
        workspace_features: bool = False,
        reward_step: float = 0.0,
        reward_success: float = 1.0,
        reward_failure: float = -1.0,
        table_cache_size: int = 4096,
        render_size: tuple[int, int] = (480, 640),
        geometry_features: bool = False,
        pool_size: int = 0,
        pool_seed: int = 0,
        pool_workers: int | None = None,
        hold_budget: int = 1,
    ) -> None:
        check_int("AssemblySeq3DEnv.hold_budget", hold_budget, lo=0, hi=MAX_ASSEMBLY_PARTS,
                  hint="0: every placed cluster must stand; 1: one holder")
        self.hold_budget = int(hold_budget)
        self._budget_tables: OrderedDict[FramesValidityTable, FramesValidityTable] = OrderedDict()
        super().__init__(min_parts, max_parts, assemblies, robot, render_mode, workspace_features, reward_step,
                         reward_success, reward_failure, table_cache_size, render_size, geometry_features,
                         pool_size, pool_seed, pool_workers)

    # ------------------------------------------------------------------ the level's hooks
    def _make_layout(self, workspace_features: bool, geometry_features: bool) -> ObservationLayout3D:
        if geometry_features:
            raise ValueError("geometry_features=True: not available on AssemblySeq3D-v0 (part_pose, surface_relation "
                             "and surface_relation_axis carry the 3D geometry); leave it False")
        return ObservationLayout3D(self.max_parts, self.robot, workspace_features)

    def _build_pool(self, pool_size: int, pool_seed: int, pool_workers: int | None) -> list:
        from asp_gym.episodes import build_pool

        return build_pool(pool_size, min_parts=self.min_parts, max_parts=self.max_parts, robot=self.robot,
                          seed=pool_seed, workers=pool_workers, level=self.level, hold_budget=self.hold_budget)

    def _default_sampler(self) -> Callable[[np.random.Generator], Assembly3D]:
        from asp_gym.generator3d import FrameGenerator

        return FrameGenerator(min_parts=self.min_parts, max_parts=self.max_parts).sample

    @property
    def checker(self):
        if self._checker is None:
            from asp_gym.sim.checker3d import FramesChecker

            self._checker = FramesChecker(self.robot)
        return self._checker

    def _table_key(self) -> tuple:
        return ("table", self.level, self.robot, self.hold_budget)

    def _new_table(self, assembly: Assembly3D) -> FramesValidityTable:
        return self.checker.table(assembly, hold_budget=self.hold_budget)

    def _episode_table(self, table: FramesValidityTable) -> FramesValidityTable:
        if table.hold_budget == self.hold_budget:
            return table
        cache = self._budget_tables
        out = cache.get(table)
        if out is None:
            out = cache[table] = table.with_hold_budget(self.hold_budget)
            if len(cache) > self._table_cache_size:
                cache.popitem(last=False)
        else:
            cache.move_to_end(table)
        return out

    def _failure_detail(self, reason: FailureReason, culprits: tuple[int, ...]) -> dict | None:
        return {_DETAIL_KEYS[reason]: list(culprits)} if culprits else None

    def _held(self) -> int:
        return self.table.stability.held_parts(self.state) if self.state else 0

    def _level_info(self) -> dict[str, Any]:
        return {"held": parts_from_state(self._held())}

    def _obs(self) -> dict[str, np.ndarray]:
        return self._layout.observe(self._static_obs, self.graph.num_parts, self.state, self._held())

    # ------------------------------------------------------------------ rendering
    def _render_kwargs(self) -> dict[str, Any]:
        return {"stability": self.table.stability}  # the renderer marks the held parts and their holders

    def render(self):
        if self.render_mode == "ansi" and self.assembly is not None:
            return _text_view(self.assembly, self.state, self.placed, self._held())
        return super().render()

    def __getstate__(self):
        state = super().__getstate__()
        state["_budget_tables"] = OrderedDict()  # rebuilt lazily
        return state


def _text_view(assembly: Assembly3D, state: int, placed: list[int], held: int) -> str:
    """One line per part: placed mark, type, centre [mm], quarter turns and stable / held flag."""
    lines = [f"placed {len(placed)}/{assembly.num_parts}: order {list(placed)}; held {list(parts_from_state(held))}"]
    for i, p in enumerate(assembly.parts):
        on = (state >> i) & 1
        flag = ("held" if (held >> i) & 1 else "stable") if on else ""
        lines.append(f"[{'x' if on else ' '}] {i:2d}: {p.type.name.lower():<14} at ({p.x_mm:.0f}, {p.y_mm:.0f}, "
                     f"{p.z_mm:.0f}) mm, rot {p.rot} {flag}".rstrip())
    return "\n".join(lines) + "\n"
