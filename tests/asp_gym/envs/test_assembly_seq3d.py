"""AssemblySeq3D-v0 on hand-built 3D frames whose tables carry the real stability facts of the assembly and
hand-set robot facts (every part reachable by one variant unless a test sets blockers or holders)."""

import itertools
import pickle

import gymnasium as gym
import numpy as np
import pytest

import asp_gym  # noqa: F401  (registers the envs)
from asp_gym.assembly import Assembly, Part
from asp_gym.assembly3d import Assembly3D, Part3D
from asp_gym.core3d import FramesValidityTable
from asp_gym.envs.assembly_seq3d import AssemblySeq3DEnv
from asp_gym.episodes import PooledAssembly
from asp_gym.parts import PartType as T
from asp_gym.stability import stability_facts

ENV_ID = "AssemblySeq3D-v0"
STAND = (0, 1, 0)  # local x (the profile's long axis) -> world -z


def facts_table(assembly, hold_budget=1, blocked=None, holder_blocked=None) -> FramesValidityTable:
    """The assembly's stability facts with one variant per part; ``blocked`` / ``holder_blocked``:
    {part: bitmask}."""
    n = assembly.num_parts
    neighbours = [int(sum(1 << j for j in np.flatnonzero(assembly.touching[i]))) for i in range(n)]
    grounded = assembly.on_table & (assembly.part_types != int(T.ANGLE_BRACKET))

    def column(bits):
        return np.array([[(bits or {}).get(i, 0)] for i in range(n)], dtype=np.int64)

    return FramesValidityTable(np.ones((n, 1), bool), column(blocked), column(holder_blocked),
                               np.array(neighbours, np.int64), grounded, stability_facts(assembly), hold_budget)


def bridge() -> Assembly3D:
    """Posts 0 and 2 (100 mm, 160 mm apart), beam 1 resting on both tops (numbered by the distance from the
    robot base): the beam stands once both posts are placed; after one post it is held."""
    return Assembly3D([Part3D(T.POST, 500, 0, 50, STAND), Part3D(T.POST, 500, 160, 50, STAND),
                       Part3D(T.LONG_PROFILE, 500, 80, 110, (0, 0, 1))])


def cantilevers() -> Assembly3D:
    """Post 0 with an off-centre profile 1 on its top, post 2 with profile 3, and a far profile 4 lying on
    the table: 1 and 3 are held whenever they are placed."""
    return Assembly3D([Part3D(T.POST, 500, 0, 50, STAND), Part3D(T.SHORT_PROFILE, 520, 0, 110),
                       Part3D(T.POST, 500, 200, 50, STAND), Part3D(T.SHORT_PROFILE, 520, 200, 110),
                       Part3D(T.LONG_PROFILE, 700, 100, 10, (0, 0, 1))])


def records(hold_budget=1):
    return [PooledAssembly(a, facts_table(a, hold_budget)) for a in (bridge(), cantilevers())]


def make(items, **kw):
    return gym.make(ENV_ID, assemblies=items, max_parts=kw.pop("max_parts", 6), **kw)


def play(env, order, assembly=None):
    obs, info = env.reset(options={"assembly": assembly} if assembly is not None else None)
    for a in order:
        obs, reward, terminated, truncated, info = env.step(a)
    return obs, reward, terminated, info


def test_registered_and_spaces():
    env = make(records())
    assert env.spec.max_episode_steps == asp_gym.MAX_ASSEMBLY_PARTS
    u = env.unwrapped
    assert isinstance(u, AssemblySeq3DEnv) and u.level == "frames3d" and u.hold_budget == 1
    assert u.max_surfaces == 36 and env.action_space.n == 6
    obs, info = env.reset(seed=0)
    assert obs["surface_relation"].shape == (36, 36) and obs["part_pose"].shape == (6, 12)
    assert obs["part_status"].shape == (6, 2) and obs["surface_relation_axis"].dtype == np.int8
    assert env.observation_space.contains(obs) and info["held"] == ()
    assert make(records(), max_parts=15).unwrapped.max_parts == 15
    assert AssemblySeq3DEnv.__init__.__defaults__[:2] == (3, 15)


def test_gymnasium_check_env():
    from gymnasium.utils.env_checker import check_env

    check_env(make(records()).unwrapped, skip_render_check=True)


# 2-D graph arrays are deliberate (a graph features extractor reads them); SB3 only recommends 1-D.
@pytest.mark.filterwarnings("ignore:Your observation .* has an unconventional shape")
def test_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env

    check_env(make(records()).unwrapped, warn=True)


def run_episodes(env, seed, episodes=6):
    rng = np.random.default_rng(seed)
    trace = []
    obs, info = env.reset(seed=seed)
    for _ in range(episodes):
        done = False
        while not done:
            valid = np.flatnonzero(info["action_mask"])
            a = int(rng.choice(valid)) if len(valid) else 0
            obs, r, terminated, truncated, info = env.step(a)
            trace.append((a, r, info["failure"], info["held"], obs["part_status"].tobytes()))
            done = terminated or truncated
        obs, info = env.reset()
        trace.append(info["assembly"])
    return trace


def test_same_seed_same_episodes():
    assert run_episodes(make(records()), 3) == run_episodes(make(records()), 3)
    assert run_episodes(make(records()), 3) != run_episodes(make(records()), 4)


def test_pickle_mid_episode():
    env = make(records()).unwrapped
    env.reset(options={"assembly": records()[1]})
    env.step(0)
    copy = pickle.loads(pickle.dumps(env))
    for e in (env, copy):
        obs, reward, terminated, _, info = e.step(1)
        assert info["held"] == (1,) and not terminated
    assert np.array_equal(obs["part_status"], copy._obs()["part_status"])
    assert copy.table == env.table and copy.placed == env.placed == [0, 1]


def test_bridge_needs_the_holder_exactly_for_the_orders_that_place_the_beam_between_the_posts():
    a = bridge()
    assert [p.type for p in a.parts] == [T.POST, T.LONG_PROFILE, T.POST]
    for budget, expected in ((0, {(0, 2, 1), (2, 0, 1)}), (1, {(0, 2, 1), (2, 0, 1), (0, 1, 2), (2, 1, 0)})):
        record = PooledAssembly(a, facts_table(a, hold_budget=1))  # the env applies its own budget
        env = make([record], hold_budget=budget)
        succeeded = set()
        for order in itertools.permutations(range(3)):
            _, reward, terminated, info = play(env, order, record)
            assert env.unwrapped.table.hold_budget == budget
            assert info["is_success"] == env.unwrapped.table.is_valid_sequence(order)
            if info["is_success"]:
                succeeded.add(order)
                assert reward == 1.0
        assert succeeded == expected
        _, _, _, info = play(env, env.unwrapped.table.first_valid_order(), record)
        assert info["is_success"] and info["held"] == ()


def test_held_and_stable_flags_follow_the_state():
    env = make(records())
    obs, _, terminated, info = play(env, [0, 1], records()[1])
    assert not terminated and info["held"] == (1,)
    assert obs["part_status"][:5].tolist() == [[1, 0], [0, 1], [0, 0], [0, 0], [0, 0]]
    assert obs["part_features"][:5, 0].tolist() == [1, 1, 0, 0, 0]


@pytest.mark.parametrize("budget, order, failure, detail", [
    (0, [0, 1], "unstable", {"held_parts": [1]}),
    (1, [0, 1, 2, 3], "over_hold_budget", {"held_parts": [1, 3]}),
    (1, [0, 1, 4], "holder_blocks", {"blocking_holders": [1]}),
    (1, [0, 4], "blocked", {"blocking_parts": [0]}),
    (1, [1], "unsupported", {}),
    (1, [0, 0], "already_placed", {}),
    (1, [5], "not_a_part", {}),
])
def test_failure_reasons_with_their_culprits(budget, order, failure, detail):
    a = cantilevers()
    table = facts_table(a, budget, blocked={4: 0b1} if failure == "blocked" else None,
                        holder_blocked={4: 0b10} if failure == "holder_blocks" else None)
    env = make([PooledAssembly(a, table)], hold_budget=budget)
    obs, reward, terminated, info = play(env, order)
    assert terminated and reward == -1.0 and not info["is_success"]
    assert info["failure"] == failure and info["failure_detail"] == detail
    assert info["placed"] == tuple(order[:-1]) and env.observation_space.contains(obs)


def test_a_frame_that_never_stands_ends_in_a_dead_end():
    env = make(records())
    _, reward, terminated, info = play(env, [4, 0, 1, 2], records()[1])  # 3 next would be a second hold
    assert terminated and reward == -1.0 and info["failure"] == "dead_end"
    assert info["failure_detail"] == {"remaining": [3]} and info["action_mask"].sum() == 0


def test_observation_pose_and_workspace():
    env = make(records(), workspace_features=True)
    obs, _ = env.reset(options={"assembly": records()[1]})
    a = cantilevers()
    centres = np.array([[p.x_mm, p.y_mm, p.z_mm] for p in a.parts]) / 1000
    assert np.allclose(obs["part_pose"][:5, :3], centres, atol=1e-6) and np.all(obs["part_pose"][5] == 0)
    for i, p in enumerate(a.parts):
        assert np.array_equal(obs["part_pose"][i, 3:].reshape(3, 3), p.orientation.matrix)
    assert np.allclose(obs["part_workspace"][:5, 0], np.hypot(centres[:, 0], centres[:, 1]), atol=1e-6)
    assert obs["surface_mask"].sum() == 30 and obs["part_mask"].tolist() == [1] * 5 + [0]


def test_pose_in_a_turned_robot_base_frame():
    import dataclasses

    from asp_gym.envs.observation3d import part_pose_m
    from asp_gym.sim.robot import get_robot

    robot = dataclasses.replace(get_robot("iiwa7"), base_pos_m=(0.1, 0.2, 0.0), base_yaw_deg=90.0)
    pose = part_pose_m(bridge(), robot)
    beam = bridge().parts[1]
    assert np.allclose(pose[1, :3], [(beam.y_mm / 1000 - 0.2), -(beam.x_mm / 1000 - 0.1), beam.z_mm / 1000])
    turn = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]])  # world directions in the base frame
    assert np.allclose(pose[1, 3:].reshape(3, 3), turn @ beam.orientation.matrix)


def test_wrong_items_and_arguments_are_refused():
    flat = Assembly([Part(T.LONG_PROFILE, 500, 0, 0)])
    with pytest.raises(TypeError, match="Assembly3D.from_flat"):
        make([flat])
    with pytest.raises(ValueError, match="geometry_features"):
        make(records(), geometry_features=True)
    with pytest.raises(ValueError, match="hold_budget"):
        make(records(), hold_budget=-1)
    with pytest.raises(ValueError, match="max_parts=5"):
        make(records(), max_parts=4).reset(options={"assembly": records()[1]})
    flat_record = PooledAssembly(flat, facts_table(Assembly3D.from_flat(flat)))  # a 3D table, a flat assembly
    with pytest.raises(TypeError, match=r"\.assembly: expected an Assembly3D.*from_flat"):
        make(records()).reset(options={"assembly": flat_record})
    with pytest.raises(TypeError, match=r"\.table: expected an asp_gym.core3d.FramesValidityTable"):
        make(records()).reset(options={"assembly": PooledAssembly(bridge(), _flat_table(3))})


def _flat_table(n):
    from asp_gym.core import ValidityTable

    return ValidityTable(np.ones((n, 1), bool), np.zeros((n, 1), np.int64), np.zeros(n, np.int64), np.ones(n, bool))


def test_render_ansi_lists_the_flags():
    env = make(records(), render_mode="ansi")
    play(env, [0, 1], records()[1])
    text = env.render()
    assert "held [1]" in text and "[x]  1: short_profile" in text and text.count("held") == 2


# ---------------------------------------------------------------- the default source: FrameGenerator + FramesChecker
def test_default_source_builds_real_tables_and_an_expert_free_plan_replays():
    from asp_gym.sim.checker3d import FramesChecker

    env = gym.make(ENV_ID, min_parts=3, max_parts=5)
    checker = FramesChecker()
    replayed = 0
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        u = env.unwrapped
        assert isinstance(u.assembly, Assembly3D) and 3 <= u.assembly.num_parts <= 5
        assert u.table == checker.table(u.assembly, hold_budget=1) and env.observation_space.contains(obs)
        order = u.table.first_valid_order()
        if order is None:
            continue
        _, reward, terminated, info = play(env, order, u.assembly)
        assert terminated and info["is_success"] and reward == 1.0 and info["held"] == ()
        replayed += 1
    assert replayed >= 2  # the natural mix has feasible frames


def test_default_source_with_budget_zero_and_the_gymnasium_checker():
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID, min_parts=3, max_parts=4, hold_budget=0)
    env.reset(seed=0)
    assert env.unwrapped.table.hold_budget == 0
    check_env(env.unwrapped, skip_render_check=True)


def test_pool_of_generated_frames_matches_build_pool():
    from asp_gym.episodes import build_pool

    env = AssemblySeq3DEnv(pool_size=2, pool_seed=7, pool_workers=1, min_parts=3, max_parts=4)
    expected = build_pool(2, min_parts=3, max_parts=4, seed=7, workers=1, level="frames3d")
    seen = set()
    for seed in range(6):
        env.reset(seed=seed)
        i = [p.assembly for p in expected].index(env.assembly)
        assert env.table == expected[i].table
        seen.add(i)
    assert env._checker is None and seen == {0, 1}  # no MuJoCo at reset
    clone = pickle.loads(pickle.dumps(env))
    o1, _ = env.reset(seed=3)
    o2, _ = clone.reset(seed=3)
    assert all(np.array_equal(o1[k], o2[k]) for k in o1)


def test_an_assembly_json_file_is_every_episode(tmp_path):
    path = tmp_path / "frame.json"
    path.write_text(cantilevers().to_json(), encoding="utf-8")
    env = gym.make(ENV_ID, assemblies=str(path), max_parts=5)
    for seed in (0, 1):
        env.reset(seed=seed)
        assert env.unwrapped.assembly == cantilevers()
    flat = tmp_path / "flat.json"
    flat.write_text(Assembly([Part(T.LONG_PROFILE, 500, 0, 0)]).to_json(), encoding="utf-8")
    with pytest.raises(asp_gym.InvalidAssemblyError, match="flat"):
        gym.make(ENV_ID, assemblies=str(flat))


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:Your observation .* has an unconventional shape")
def test_maskable_ppo_short_run():
    from sb3_contrib import MaskablePPO

    e = make(records())
    model = MaskablePPO("MultiInputPolicy", e, n_steps=64, batch_size=32, n_epochs=1, seed=0, verbose=0)
    model.learn(total_timesteps=128)
    obs, info = e.reset(seed=1)
    action, _ = model.predict(obs, action_masks=e.unwrapped.action_masks())
    assert info["action_mask"][int(action)] == 1


def test_render_rgb_array_marks_the_held_part():
    pytest.importorskip("asp_gym.sim.render3d")  # the 3D pictures (helper 5's branch) once merged
    env = make(records(), render_mode="rgb_array", render_size=(120, 160))
    env.reset(options={"assembly": records()[1]})
    env.step(0)
    stable = env.render()
    env.step(1)  # profile 1 is held now: its colour and its holder appear
    held = env.render()
    assert stable.shape == held.shape == (120, 160, 3) and stable.dtype == np.uint8
    assert not np.array_equal(stable, held)
    env.close()
