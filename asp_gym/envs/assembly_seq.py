"""``AssemblySeq-v0``: place the parts of a flat metal assembly one at a time with a 7-DoF arm."""

from __future__ import annotations

import os
from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from asp_gym.assembly import MAX_ASSEMBLY_PARTS, Assembly
from asp_gym.checks import check_float, check_int
from asp_gym.core import FailureReason, ValidityTable, parts_from_state
from asp_gym.envs.observation import ObservationLayout
from asp_gym.episodes import (
    EpisodeItem,
    EpisodePool,
    assembly_from_path,
    build_pool,
    episode_robot,
    is_item_with_table,
    resolve_item,
)
from asp_gym.generator import AssemblyGenerator
from asp_gym.graph import AssemblyGraph
from asp_gym.sim.robot import RobotSpec

__all__ = ["AssemblySeqEnv"]

AssemblySource = Sequence[EpisodeItem] | EpisodePool | Callable[[np.random.Generator], Assembly] | str | os.PathLike | None

_RESET_OPTION = "reset(options={'assembly': ...})"  # how the messages name an assembly passed to reset


class AssemblySeqEnv(gym.Env):
    """
    ## Description
    Robotic Assembly Sequence Planning (after the Graph Assembly Network thesis, ch. 4-5). An assembly is a
    set of flat aluminium parts (short profiles, long profiles, angle brackets) lying on a table in front
    of a 7-DoF KUKA LBR iiwa-class arm with a parallel gripper. Starting with nothing placed, the agent
    picks which part the robot places next. A placement is possible only when the robot can carry it out:
    inverse kinematics reaches every pose of a top-down descent from 15 cm above the target, the arm,
    gripper and held part hit no already placed part along the way (for at least one grasp variant), and
    the part is supported (the first part is a profile; every later part touches a placed part). Those
    checks run in MuJoCo once per assembly (:func:`asp_gym.sim.build_validity_table`); steps then use the
    pure core :class:`asp_gym.core.ValidityTable`, shared with the expert and the planners. Some
    assemblies are infeasible: no order completes them.

    ## Action Space
    ``Discrete(max_parts)``: action ``i`` places part ``i`` (parts numbered as in the thesis, from the one
    closest to the world origin = robot base). Indices ``>= assembly.num_parts`` are padding. An action is
    a Python int or a NumPy integer (a 0-d integer array too); anything else (bool, float, str, a shaped
    array) raises ``TypeError``, and an integer outside ``[0, max_parts)`` raises ``ValueError``.

    ## Observation Space
    A ``Dict`` of padded arrays holding the thesis's assembly graph at the current state
    (``P = max_parts``, ``M = 4 * max_parts`` surface slots):

    All lengths are in metres [m] (SI; :mod:`asp_gym.geometry`).

    | key                 | shape    | dtype   | content                                                        |
    |---------------------|----------|---------|----------------------------------------------------------------|
    | ``part_features``   | (P, 3)   | float32 | ``[assembled-flag, part-type, part-id]`` (0 on padding rows)    |
    | ``part_mask``       | (P,)     | int8    | 1 for real parts                                               |
    | ``surface_features``| (M, 2)   | float32 | ``[surface-type, surface-id]``                                 |
    | ``surface_mask``    | (M,)     | int8    | 1 for real surfaces                                            |
    | ``surface_part``    | (M,)     | int64   | index of the part owning each surface (0 on padding)            |
    | ``surface_relation``| (M, M)   | float32 | 1 same part, -1 orthogonal, parallel distance [m], 0 self       |
    | ``part_workspace``  | (P, 3)   | float32 | only with ``workspace_features=True``: ``[radius, x, y]`` [m] of |
    |                     |          |         | each part centre in the robot base frame                        |
    | ``surface_workspace``| (M, 4)  | float32 | only with ``geometry_features=True``: ``[nx, ny, x, y]`` (unit   |
    |                     |          |         | normal; centre [m]) of each face in the robot base frame        |
    | ``surface_contact`` | (M, M, 4)| float32 | only with ``geometry_features=True``: ``[facing (0/1), overlap,``|
    |                     |          |         | ``lo, hi]`` [m] of every face pair                              |

    The graph is invariant to rotating or mirroring the whole assembly. Reachability, however, depends
    on where the assembly sits relative to the robot base, which the graph cannot see; ``part_workspace``
    (:func:`asp_gym.geometry.part_workspace_m`) exposes it for learners that want it (it is not rotation
    invariant, by design). ``geometry_features`` adds the face geometry of
    :func:`asp_gym.geometry.surface_workspace_m` and :func:`asp_gym.geometry.surface_contact_m`, the inputs
    of graph learners with geometric features. The state-independent arrays are built once per assembly
    and kept, so a reset only copies them (:class:`asp_gym.envs.observation.ObservationLayout`).

    ## Starting State
    Nothing placed. The assembly comes from ``options["assembly"]`` if given, else from the episode
    source: a sequence of assemblies (drawn uniformly with the env's seeded RNG) or a sampler callable
    ``sampler(np_random) -> Assembly``; by default a seeded :class:`asp_gym.generator.AssemblyGenerator`
    of ``min_parts``..``max_parts`` parts (a natural mix of feasible and infeasible assemblies).
    Items of a sequence (and ``options["assembly"]``) may carry their validity table: any object with
    ``.assembly`` and ``.table`` (:class:`asp_gym.episodes.AssemblyWithTable`, e.g. the records of
    ``experts.load_dataset(path)`` or a split of it); then no MuJoCo check runs at reset. A path (``str``
    or ``os.PathLike``) names one assembly JSON file (every episode is that assembly); a dataset directory
    is refused with the hint to pass ``experts.load_dataset(path)`` (asp_gym does not read datasets). With
    ``pool_size=N`` and no ``assemblies``, N generated assemblies and their tables are built up front
    (:func:`asp_gym.episodes.build_pool`, in worker processes) and episodes are drawn from them.

    ## Rewards
    ``reward_step`` (default 0) for a valid placement that does not finish, ``reward_success`` (default
    +1) for placing the last part, ``reward_failure`` (default -1) for an invalid action or a placement
    that leaves a dead end.

    ## Episode End
    Terminates on success (all parts placed), on an invalid action (never an exception), or when a valid
    placement leaves a dead end (parts remain but no action is valid). Truncation comes only from the
    registered ``TimeLimit`` (``max_episode_steps=24``), which a terminating episode never reaches.

    ## Information
    Every ``reset`` and ``step`` returns ``info`` with ``action_mask`` (np.int8, shape (P,)),
    ``is_success`` (bool), ``failure`` (None or one of ``"dead_end"``, ``"already_placed"``,
    ``"not_a_part"``, ``"unreachable"``, ``"blocked"``, ``"unsupported"``), ``failure_detail`` (a dict,
    empty unless there is a detail such as ``{"blocking_parts": [2, 5]}`` or ``{"remaining": [...]}``), ``placed`` (tuple of part
    indices in placement order), ``num_parts``, ``assembly`` (the episode's
    :class:`~asp_gym.assembly.Assembly`, for policies that read the part poses) and ``robot`` (the name of
    the env's robot, so that a learned policy can check it was trained for it). ``env.unwrapped.action_masks()`` returns the mask too
    (all ones before the first reset, when no assembly is loaded).

    ## Arguments
    :param min_parts: smallest assembly of the default generator.
    :param max_parts: padding size of the observation/action spaces and largest generated assembly.
    :param assemblies: the episode source (see Starting State: a sequence, a sampler, or an assembly JSON
        file's path; or another env's ``episode_pool``, whose caches it then shares); each assembly must have at
        most ``max_parts`` parts.
    :param robot: a :class:`asp_gym.sim.RobotSpec` or registered robot name (default: the robot of
        ``assemblies`` when it records one, like an expert dataset, else ``"iiwa7"``); a robot other
        than the one a dataset's tables were built for raises ValueError.
    :param render_mode: ``"rgb_array"`` (MuJoCo offscreen, placed parts solid, pending parts as ghosts,
        the arm at its last placement) or ``"ansi"`` (a text plan view).
    :param workspace_features: add ``part_workspace`` to the observation.
    :param geometry_features: add ``surface_workspace`` and ``surface_contact`` to the observation.
    :param pool_size: without ``assemblies``: draw episodes from this many generated assemblies whose
        tables are built at construction (0: a fresh assembly and table at every reset).
    :param pool_seed: seed of the pool's assemblies.
    :param pool_workers: processes building the pool's tables (None: every available CPU).
    :param reward_step, reward_success, reward_failure: reward values (see Rewards).
    :param table_cache_size: number of validity tables and observation templates kept for assemblies
        from a sampler or ``options["assembly"]`` (an LRU keyed by assembly); a sequence source keeps
        those of all its items.
    :param render_size: (height, width) of rgb_array frames [px].

    ## Version History
    * v0: initial version. Unit change within v0 (session 8, before any release): ``surface_relation``,
      ``part_workspace`` and ``surface_contact``'s ``overlap, lo, hi`` were in centimetres and are now in
      metres (values / 100; ``surface_workspace`` was already in metres), and the observation space's
      length bounds are 4 m instead of 400 cm. Learned models keep their behaviour: each scales the metres
      to the unit it was trained on (:attr:`agents.features.FeatureConfig.relation_unit_m` and siblings).
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 2}
    level = "flat"  # the assemblies' level (asp_gym.episodes checks items against it)
    _assembly_class = Assembly  # what an assemblies= path is read as

    def __init__(
        self,
        min_parts: int = 3,
        max_parts: int = 7,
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
    ) -> None:
        check_int("AssemblySeqEnv.max_parts", max_parts, lo=1, hi=MAX_ASSEMBLY_PARTS, hint="asp_gym.MAX_ASSEMBLY_PARTS is the largest")
        check_int("AssemblySeqEnv.min_parts", min_parts, lo=1, hi=max_parts, hint="at most max_parts")
        for name, value in (("reward_step", reward_step), ("reward_success", reward_success),
                            ("reward_failure", reward_failure)):
            check_float(f"AssemblySeqEnv.{name}", value)
        check_int("AssemblySeqEnv.table_cache_size", table_cache_size, lo=0)
        check_int("AssemblySeqEnv.pool_size", pool_size, lo=0)
        check_int("AssemblySeqEnv.pool_seed", pool_seed, lo=0)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is not one of {self.metadata['render_modes']}")
        self.min_parts, self.max_parts = int(min_parts), int(max_parts)
        self.robot = episode_robot(assemblies, robot)
        self._layout = self._make_layout(bool(workspace_features), bool(geometry_features))
        self.max_surfaces = self._layout.max_surfaces
        self.render_mode = render_mode
        self.render_size = tuple(render_size)
        self.workspace_features = bool(workspace_features)
        self.geometry_features = bool(geometry_features)
        self.reward_step, self.reward_success, self.reward_failure = (
            float(reward_step), float(reward_success), float(reward_failure))
        self._pool, self._source = self._make_source(assemblies, int(pool_size), int(pool_seed), pool_workers)
        self._table_cache: OrderedDict[Assembly, ValidityTable] = OrderedDict()
        self._obs_cache: OrderedDict[Assembly, tuple[AssemblyGraph, dict[str, np.ndarray]]] = OrderedDict()
        self._table_cache_size = int(table_cache_size)

        self.observation_space = self._layout.space()
        self.action_space = spaces.Discrete(self.max_parts)

        self.assembly: Assembly | None = None
        self.table: ValidityTable | None = None
        self.graph: AssemblyGraph | None = None
        self.state = 0
        self.placed: list[int] = []
        self._done = False
        self._last_info: dict[str, Any] = {}
        self._static_obs: dict[str, np.ndarray] = {}
        self._last_variant: tuple[int, int] | None = None
        self._checker = None  # created lazily (MuJoCo), dropped when pickling
        self._renderer = None

    # ------------------------------------------------------------------ episode source
    def _make_source(self, assemblies: AssemblySource, pool_size: int, pool_seed: int, pool_workers: int | None
                     ) -> tuple[EpisodePool | None, Callable[[np.random.Generator], Assembly] | None]:
        """``(pool, None)`` for a sequence (or a pre-built pool), ``(None, sampler)`` otherwise."""
        if pool_size < 0:
            raise ValueError(f"pool_size={pool_size} must be >= 0 (0: a fresh assembly at every reset)")
        if pool_size and assemblies is not None:
            raise ValueError("pool_size: builds a pool from the default generator; it cannot be combined with "
                             "assemblies (pass only one of them)")
        if pool_size:
            items = self._build_pool(pool_size, pool_seed, pool_workers)
            return EpisodePool(items, self.max_parts, level=self.level), None
        if isinstance(assemblies, EpisodePool):
            return assemblies.for_env(self.level, self.max_parts), None
        if assemblies is None:
            return None, self._default_sampler()
        if callable(assemblies):
            return None, assemblies
        if isinstance(assemblies, (str, os.PathLike)):
            assembly = assembly_from_path(assemblies, self._assembly_class)
            self._check_size(assembly, os.fspath(assemblies))
            return EpisodePool([assembly], self.max_parts, level=self.level), None
        if isinstance(assemblies, self._assembly_class) or is_item_with_table(assemblies):
            raise TypeError(f"assemblies: expected a sequence of assemblies (or of records), got one "
                            f"{type(assemblies).__name__}; wrap it in a list")
        return EpisodePool(assemblies, self.max_parts, level=self.level), None

    @property
    def episode_pool(self) -> EpisodePool | None:
        """The pool episodes are drawn from (None when they come from a sampler or the default generator).
        Pass it as ``assemblies=`` to further envs (a vector env's) to share what it has parsed and built
        (:class:`~asp_gym.episodes.EpisodePool`)."""
        return self._pool

    def _table_key(self) -> tuple:
        """What a pooled bare assembly's table depends on besides the assembly (an ``EpisodePool.derived`` key)."""
        return ("table", self.level, self.robot)

    # Hooks of the level (AssemblySeq3DEnv overrides them; this class's are the flat level's).
    def _make_layout(self, workspace_features: bool, geometry_features: bool) -> ObservationLayout:
        return ObservationLayout(self.max_parts, self.robot, workspace_features, geometry_features)

    def _build_pool(self, pool_size: int, pool_seed: int, pool_workers: int | None) -> list:
        return build_pool(pool_size, min_parts=self.min_parts, max_parts=self.max_parts, robot=self.robot,
                          seed=pool_seed, workers=pool_workers)

    def _default_sampler(self) -> Callable[[np.random.Generator], Assembly]:
        return AssemblyGenerator(min_parts=self.min_parts, max_parts=self.max_parts).sample

    def _new_table(self, assembly: Assembly) -> ValidityTable:
        return self.checker.table(assembly)

    def _episode_table(self, table: ValidityTable) -> ValidityTable:
        """The table an episode runs on, from the one its item carries or the env built."""
        return table

    def _failure_detail(self, reason: FailureReason, culprits: tuple[int, ...]) -> dict | None:
        return {"blocking_parts": list(culprits)} if culprits else None

    def _level_info(self) -> dict[str, Any]:
        """Keys the level adds to ``info``."""
        return {}

    def _render_kwargs(self) -> dict[str, Any]:
        """Keyword arguments the level adds to :meth:`asp_gym.sim.render.SceneRenderer.render`."""
        return {}

    def _check_size(self, assembly: Assembly, where: str) -> None:
        n = assembly.num_parts
        if n > self.max_parts:
            raise ValueError(f"{where}: the assembly has {n} parts, more than this env's max_parts="
                             f"{self.max_parts}; make the env with max_parts={n} (or more)")

    @property
    def checker(self):
        if self._checker is None:
            from asp_gym.sim.checker import PlacementChecker

            self._checker = PlacementChecker(self.robot)
        return self._checker

    def validity_table(self, assembly: Assembly) -> ValidityTable:
        """The (cached) validity table of ``assembly`` for this env's robot."""
        cache = self._table_cache
        table = cache.get(assembly)
        if table is None:
            table = self._new_table(assembly)
            cache[assembly] = table
            if len(cache) > self._table_cache_size:
                cache.popitem(last=False)
        else:
            cache.move_to_end(assembly)
        return table

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        item = options.get("assembly")
        if item is None and self._pool is not None:
            pool = self._pool
            i = pool.draw(self.np_random)
            assembly, table = pool.get(i)
            if table is None:
                table = pool.derived(self._table_key(), i, lambda: self._new_table(assembly))
            cached = pool.derived(self._layout, i, lambda: self._build_static_obs(assembly))
        else:
            where = _RESET_OPTION if item is not None else "the assemblies= sampler's assembly"
            assembly, table = resolve_item(self._source(self.np_random) if item is None else item, where, self.level)
            self._check_size(assembly, where)
            if table is None:
                table = self.validity_table(assembly)
            cached = self._obs_cache.get(assembly)
            if cached is None:
                cached = self._build_static_obs(assembly)
                self._obs_cache[assembly] = cached
                if len(self._obs_cache) > self._table_cache_size:
                    self._obs_cache.popitem(last=False)
        self.assembly = assembly
        self.table = self._episode_table(table)
        self.graph, self._static_obs = cached
        self._bit_index = np.arange(self.graph.num_parts)
        self.state = 0
        self.placed = []
        self._done = False
        self._last_variant = None
        info = self._info(None, None)
        return self._obs(), info

    def step(self, action):
        if self.assembly is None:
            raise RuntimeError("call reset() before step()")
        # An action is a part index: a Python int or a NumPy integer scalar (SB3 passes np.int64, sometimes
        # as a 0-d array). A bool, float, str or shaped array is refused, not coerced by int().
        if isinstance(action, np.ndarray) and action.shape == () and np.issubdtype(action.dtype, np.integer):
            action = action[()]
        if isinstance(action, bool) or not isinstance(action, (int, np.integer)):
            text = repr(action) if len(repr(action)) <= 60 else repr(action)[:57] + "..."
            raise TypeError(f"action {text} ({type(action).__name__}): expected an integer part index in "
                            f"[0, {self.max_parts}) (a Python int or a NumPy integer scalar)")
        a = int(action)
        if not 0 <= a < self.max_parts:
            raise ValueError(f"action {a} is outside the action space Discrete({self.max_parts}): expected a part "
                             f"index in [0, {self.max_parts})")
        if self._done:
            info = dict(self._last_info, action_mask=self.action_masks())
            return self._obs(), 0.0, True, False, info
        table = self.table
        reason, blockers = table.reason(self.state, a) if a < table.num_parts else (FailureReason.NOT_A_PART, ())
        if reason is not None:
            self._done = True
            info = self._info(reason.value, self._failure_detail(reason, blockers))
            return self._obs(), self.reward_failure, True, False, info
        variants = table.free_variants(self.state, a)
        self._last_variant = (a, variants[0])
        self.state |= 1 << a
        self.placed.append(a)
        if self.state == table.full_state:
            self._done = True
            info = self._info(None, None, success=True)
            return self._obs(), self.reward_success, True, False, info
        if table.valid_actions(self.state) == 0:
            self._done = True
            remaining = [i for i in range(table.num_parts) if not (self.state >> i) & 1]
            info = self._info(FailureReason.DEAD_END.value, {"remaining": remaining})
            return self._obs(), self.reward_failure, True, False, info
        return self._obs(), self.reward_step, False, False, self._info(None, None)

    def action_masks(self) -> np.ndarray:
        """np.int8 mask of the valid actions, shape (max_parts,); all ones before the first reset."""
        mask = np.zeros(self.max_parts, dtype=np.int8)
        if self.table is None:
            mask[:] = 1
            return mask
        if not self._done:
            mask[: self.table.num_parts] = (self.table.valid_actions(self.state) >> self._bit_index) & 1
        return mask

    # ------------------------------------------------------------------ observation / info
    def _build_static_obs(self, assembly: Assembly) -> tuple[AssemblyGraph, dict[str, np.ndarray]]:
        return self._layout.static(assembly)

    def _obs(self) -> dict[str, np.ndarray]:
        return self._layout.observe(self._static_obs, self.graph.num_parts, self.state)

    def _info(self, failure: str | None, detail: dict | None, success: bool = False) -> dict[str, Any]:
        info = {
            "action_mask": self.action_masks(),
            "is_success": bool(success),
            "failure": failure,
            "failure_detail": dict(detail) if detail else {},
            "placed": tuple(self.placed),
            "num_parts": self.assembly.num_parts,
            "assembly": self.assembly,
            "robot": self.robot.name,
        }
        info.update(self._level_info())
        self._last_info = info
        return dict(info, action_mask=info["action_mask"].copy())

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'ansi'")
            return None
        if self.assembly is None:
            raise RuntimeError("call reset() before render()")
        if self.render_mode == "ansi":
            from asp_gym.text_view import plan_view

            return plan_view(self.assembly, self.state, self.placed)
        if self._renderer is None:
            from asp_gym.sim.render import SceneRenderer

            self._renderer = SceneRenderer(self.robot, height=self.render_size[0], width=self.render_size[1])
        arm_q = None
        if self._last_variant is not None:
            arm_q = self.checker.final_configuration(self.assembly, *self._last_variant)
        return self._renderer.render(self.assembly, self.state, arm_q=arm_q, **self._render_kwargs())

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_checker"] = None
        state["_renderer"] = None
        state["_obs_cache"] = OrderedDict()
        return state

    def parts_placed(self) -> tuple[int, ...]:
        """Placed part indices (sorted)."""
        return parts_from_state(self.state)

