"""Episodes with their validity tables: dataset-backed pools, lazy items, generated pools, geometry features."""

from __future__ import annotations

import pickle
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from toys import synthetic_table, toy_assemblies

import asp_gym  # noqa: F401
from asp_gym import InputFileError, InvalidAssemblyError
from asp_gym.envs.assembly_seq import AssemblySeqEnv
from asp_gym.episodes import EpisodePool, PooledAssembly, build_pool, is_item_with_table
from asp_gym.geometry import surface_contact_m, surface_workspace_m
from asp_gym.sim.checker import PlacementChecker
from asp_gym.sim.robot import get_robot


class LazyRecord:
    """Like an experts dataset record: ``.assembly`` / ``.table`` computed on first access (counted)."""

    def __init__(self, assembly, table) -> None:
        self._a, self._t = assembly, table
        self.num_parts = assembly.num_parts
        self.reads = 0

    @property
    def assembly(self):
        self.reads += 1
        return self._a

    @property
    def table(self):
        self.reads += 1
        return self._t


class RobotDataset(Sequence):
    """A sequence of items that records its robot (as ``experts.Dataset`` does)."""

    def __init__(self, items, robot) -> None:
        self.items, self.robot = list(items), get_robot(robot)

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        return self.items[i]


@pytest.fixture(scope="module")
def pooled():
    """The toy assemblies with synthetic tables (no MuJoCo)."""
    return [PooledAssembly(a, synthetic_table(a, i)) for i, a in enumerate(toy_assemblies())]


def _run(env, actions_seed: int, steps: int):
    rng = np.random.default_rng(actions_seed)
    obs, info = env.reset(seed=0)
    trace = []
    for _ in range(steps):
        valid = np.flatnonzero(info["action_mask"])
        a = int(rng.choice(valid)) if len(valid) else 0
        obs, r, term, trunc, info = env.step(a)
        trace.append((a, r, term, info["failure"], obs["part_features"].tobytes()))
        if term or trunc:
            obs, info = env.reset()
    return trace


def test_items_with_tables_use_their_tables_not_mujoco(pooled):
    env = gym.make("AssemblySeq-v0", assemblies=pooled)
    trace = _run(env, 0, 60)
    u = env.unwrapped
    assert u._checker is None  # no MuJoCo checker was ever created
    assert any(t[2] for t in trace)
    # every episode's table is the item's own
    for _ in range(10):
        env.reset()
        assert any(u.table is p.table for p in pooled if p.assembly == u.assembly)


def test_pool_episodes_follow_the_item_tables(pooled):
    """An episode over an item with a table behaves as its table says (valid masks and rewards)."""
    env = AssemblySeqEnv(assemblies=pooled)
    for p in pooled:
        obs, info = env.reset(options={"assembly": p})
        assert env.table is p.table
        s = 0
        while True:
            mask = info["action_mask"][: p.table.num_parts].astype(bool)
            assert list(np.flatnonzero(mask)) == list(p.table.valid_action_list(s))
            if not mask.any():
                break
            a = int(np.flatnonzero(mask)[0])
            obs, r, term, _, info = env.step(a)
            s |= 1 << a
            if term:
                assert info["is_success"] == (s == p.table.full_state)
                break


def test_lazy_items_are_not_read_until_drawn(pooled):
    recs = [LazyRecord(p.assembly, p.table) for p in pooled]
    env = AssemblySeqEnv(assemblies=recs)
    assert all(r.reads == 0 for r in recs)  # construction checks sizes from num_parts only
    env.reset(seed=1)
    assert sum(r.reads > 0 for r in recs) == 1
    assert is_item_with_table(recs[0]) and recs[0].reads == 0


def test_same_observations_as_bare_assemblies_with_mujoco_tables():
    """Items carrying the tables the checker builds give the same episodes as bare assemblies."""
    assemblies = toy_assemblies()[:2]
    checker = PlacementChecker()
    items = [PooledAssembly(a, checker.table(a)) for a in assemblies]
    bare = gym.make("AssemblySeq-v0", assemblies=assemblies, workspace_features=True)
    pool = gym.make("AssemblySeq-v0", assemblies=items, workspace_features=True)
    assert _run(bare, 3, 40) == _run(pool, 3, 40)


def test_item_errors(pooled):
    with pytest.raises(TypeError, match=r"assemblies\[1\]: expected an Assembly or an object with .assembly"):
        AssemblySeqEnv(assemblies=[pooled[0], "not an assembly"])
    with pytest.raises(ValueError, match=r"assemblies\[0\]: the assembly has 4 parts, more than this env's max_parts=3; make the env "
                                         r"with max_parts=4"):
        AssemblySeqEnv(assemblies=[pooled[2]], max_parts=3)
    with pytest.raises(ValueError, match="empty sequence"):
        AssemblySeqEnv(assemblies=[])
    with pytest.raises(TypeError, match="wrap it in a list"):
        AssemblySeqEnv(assemblies=pooled[0])
    bad = LazyRecord(pooled[0].assembly, pooled[2].table)  # a 4-part table for a 3-part assembly
    env = AssemblySeqEnv(assemblies=[bad])
    with pytest.raises(ValueError, match=r"assemblies\[0\]: its validity table is for a 4-part assembly but the assembly has 3"):
        env.reset(seed=0)
    with pytest.raises(TypeError, match=r"reset\(options=\{'assembly': ...\}\): expected an Assembly"):
        env.reset(options={"assembly": 3})


def test_a_too_large_assembly_given_to_reset_is_named_in_the_users_terms(pooled):
    # issue 19 item 11: the message said "options['assembly']: assembly has 4 parts > max_parts=3"
    env = AssemblySeqEnv(max_parts=3)
    with pytest.raises(ValueError) as exc:
        env.reset(options={"assembly": pooled[2].assembly})
    assert str(exc.value) == ("reset(options={'assembly': ...}): the assembly has 4 parts, more than this env's "
                              "max_parts=3; make the env with max_parts=4 (or more)")
    with pytest.raises(ValueError, match=r"^reset\(options=\{'assembly': ...\}\): its validity table is for a "
                                         r"4-part assembly but the assembly has 3 parts; pass the table built"):
        AssemblySeqEnv().reset(options={"assembly": LazyRecord(pooled[0].assembly, pooled[2].table)})


def test_assemblies_may_be_an_assembly_file_and_a_dataset_path_says_what_to_pass(pooled, tmp_path):
    # issue 19 item 11: gym.make(..., assemblies=Path("d")) raised "'PosixPath' object is not iterable"
    a = pooled[2].assembly
    (tmp_path / "a.json").write_text(a.to_json())
    for src in (tmp_path / "a.json", str(tmp_path / "a.json")):
        env = gym.make("AssemblySeq-v0", assemblies=src)
        env.reset(seed=0)
        assert env.unwrapped.assembly == a
    with pytest.raises(ValueError, match=r"a.json: the assembly has 4 parts, more than this env's max_parts=3"):
        gym.make("AssemblySeq-v0", assemblies=tmp_path / "a.json", max_parts=3)
    data = tmp_path / "d"
    data.mkdir()
    (data / "manifest.json").write_text("{}")
    with pytest.raises(InputFileError) as exc:
        gym.make("AssemblySeq-v0", assemblies=data)
    assert str(exc.value) == (f"assemblies={str(data)!r}: a dataset directory, which the env does not read "
                              f"(asp_gym does not load datasets): pass assemblies=experts.load_dataset("
                              f"{str(data)!r}), whose records carry their validity tables")
    with pytest.raises(InputFileError, match="a directory, not an assembly JSON file"):
        gym.make("AssemblySeq-v0", assemblies=str(tmp_path))
    with pytest.raises(InvalidAssemblyError, match="nothing.json: no such file"):
        gym.make("AssemblySeq-v0", assemblies=tmp_path / "nothing.json")


def test_robot_comes_from_the_source(pooled):
    data = RobotDataset(pooled, "iiwa7_offset")
    assert AssemblySeqEnv(assemblies=data).robot.name == "iiwa7_offset"
    assert AssemblySeqEnv(assemblies=data, robot="iiwa7_offset").robot.name == "iiwa7_offset"
    with pytest.raises(ValueError, match="tables were built for robot 'iiwa7_offset'"):
        AssemblySeqEnv(assemblies=data, robot="iiwa7")


def test_geometry_features(pooled):
    env = AssemblySeqEnv(assemblies=pooled, workspace_features=True, geometry_features=True)
    check_env(env, skip_render_check=True)
    for p in pooled:
        obs, _ = env.reset(options={"assembly": p})
        a, m = p.assembly, len(p.assembly.surfaces)
        assert env.observation_space.contains(obs)
        np.testing.assert_array_equal(obs["surface_workspace"][:m], surface_workspace_m(a, env.robot))
        np.testing.assert_array_equal(obs["surface_contact"][:m, :m], surface_contact_m(a))
        assert not obs["surface_contact"][m:].any() and not obs["surface_workspace"][m:].any()


def test_pool_env_pickles_and_replays(pooled):
    env = AssemblySeqEnv(assemblies=[LazyRecord(p.assembly, p.table) for p in pooled])
    env.reset(seed=5)
    clone = pickle.loads(pickle.dumps(env))
    o1, _ = env.reset(seed=9)
    o2, _ = clone.reset(seed=9)
    assert all(np.array_equal(o1[k], o2[k]) for k in o1)
    pool = EpisodePool(pooled, 7)
    assert len(pickle.loads(pickle.dumps(pool))) == len(pooled)


def test_envs_given_one_pool_share_its_caches_and_run_as_separate_envs(pooled):
    first = AssemblySeqEnv(assemblies=pooled, geometry_features=True)
    pool = first.episode_pool
    second = AssemblySeqEnv(assemblies=pool, geometry_features=True)
    assert second.episode_pool is pool and pool.num_resolved == 0  # shared, not copied; nothing drawn yet
    alone = AssemblySeqEnv(assemblies=pooled, geometry_features=True)
    assert _run(second, 3, 40) == _run(alone, 3, 40)  # the same episodes as an env of its own
    _run(first, 4, 40)
    assert pool.num_resolved == len(pooled)
    for i in range(len(pooled)):  # what either env built is in the pool, once per item and layout
        assert pool.derived(first._layout, i, lambda: pytest.fail("rebuilt")) is not None
    obs, _ = second.reset(options={"assembly": pooled[0]})
    with pytest.raises(ValueError, match="read-only"):
        pool.derived(first._layout, 0, lambda: None)[1]["surface_contact"][0, 0, 0] = 1.0
    bare = AssemblySeqEnv(assemblies=pooled)  # another layout: its own arrays, no geometry keys
    shared = AssemblySeqEnv(assemblies=pool)
    o_bare, _ = bare.reset(options={"assembly": pooled[1]})
    o_shared, _ = shared.reset(options={"assembly": pooled[1]})
    assert o_shared.keys() == o_bare.keys() and "surface_contact" not in o_shared


def test_a_shared_pool_of_another_level_or_for_larger_assemblies(pooled):
    pool = EpisodePool(pooled, 7, robot=get_robot("iiwa7_offset"))
    assert AssemblySeqEnv(assemblies=pool).robot.name == "iiwa7_offset"  # the pool records the robot
    clone = pickle.loads(pickle.dumps(pool))
    assert clone.robot.name == "iiwa7_offset" and len(clone) == len(pool)
    small = max(p.assembly.num_parts for p in pooled)
    env = AssemblySeqEnv(min_parts=1, max_parts=small, assemblies=pool)
    assert env.episode_pool is not pool and env.episode_pool.max_parts == small  # its own size check
    with pytest.raises(ValueError, match="an EpisodePool of the 'frames3d' level, but this env is of the 'flat'"):
        AssemblySeqEnv(assemblies=EpisodePool(pooled, 7, level="frames3d"))


def test_build_pool_is_seeded_and_matches_the_checker():
    a = build_pool(3, min_parts=3, max_parts=4, seed=7, workers=1)
    b = build_pool(3, min_parts=3, max_parts=4, seed=7, workers=1)
    assert [x.assembly for x in a] == [x.assembly for x in b]
    checker = PlacementChecker()
    assert all(x.table == checker.table(x.assembly) for x in a)
    with pytest.raises(ValueError, match="num_assemblies=0"):
        build_pool(0)
    env = AssemblySeqEnv(pool_size=2, pool_seed=7, pool_workers=1, min_parts=3, max_parts=4)
    env.reset(seed=0)
    assert env._checker is None and len(env._pool) == 2
    with pytest.raises(ValueError, match="cannot be combined with assemblies"):
        AssemblySeqEnv(pool_size=2, assemblies=a)
