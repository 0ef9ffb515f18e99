import pickle

import gymnasium as gym
import numpy as np
import pytest
from helpers import L, flanked, replay, successful_orders, t_joint_with_bracket

import asp_gym
from asp_gym import Assembly, Part

ENV_ID = "AssemblySeq-v0"


@pytest.fixture(scope="module")
def env():
    e = gym.make(ENV_ID, max_parts=7)
    yield e
    e.close()


def test_registered_and_spaces(env):
    assert ENV_ID in gym.registry
    assert env.action_space == gym.spaces.Discrete(7)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert set(obs) == {"part_features", "part_mask", "surface_features", "surface_mask", "surface_part",
                        "surface_relation"}
    assert info["action_mask"].dtype == np.int8 and info["action_mask"].shape == (7,)
    assert info["is_success"] is False and info["failure"] is None


def test_gymnasium_check_env():
    from gymnasium.utils.env_checker import check_env

    check_env(gym.make(ENV_ID).unwrapped, skip_render_check=True)


# 2-D graph arrays are deliberate (a graph features extractor reads them); SB3 only recommends 1-D.
@pytest.mark.filterwarnings("ignore:Your observation .* has an unconventional shape")
def test_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env

    check_env(gym.make(ENV_ID).unwrapped, warn=True)


def test_action_masks_before_reset():
    e = gym.make(ENV_ID, max_parts=5)
    m = e.unwrapped.action_masks()
    assert m.dtype == np.int8 and m.tolist() == [1] * 5


def run_episode(env, seed):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    frames = [obs]
    done = False
    while not done:
        mask = info["action_mask"]
        a = int(rng.choice(np.flatnonzero(mask))) if mask.any() else 0
        obs, r, term, trunc, info = env.step(a)
        frames.append((obs, r, term, info["failure"]))
        done = term or trunc
    return env.unwrapped.assembly, frames


def test_same_seed_same_episode():
    e1, e2 = gym.make(ENV_ID), gym.make(ENV_ID)
    for seed in (0, 1, 2):
        a1, f1 = run_episode(e1, seed)
        a2, f2 = run_episode(e2, seed)
        assert a1 == a2
        assert repr(f1) == repr(f2)


def test_pickle_round_trip():
    e = gym.make(ENV_ID)
    e.reset(seed=3)
    e.step(int(np.flatnonzero(e.unwrapped.action_masks())[0]))
    f = pickle.loads(pickle.dumps(e))
    assert f.unwrapped.assembly == e.unwrapped.assembly
    assert f.unwrapped.state == e.unwrapped.state
    assert np.array_equal(f.unwrapped.action_masks(), e.unwrapped.action_masks())


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode=mode)
    obs, info = venv.reset(seed=0)
    assert obs["part_features"].shape == (2, 7, 3)
    for _ in range(10):
        masks = info["action_mask"]
        actions = np.array([int(np.flatnonzero(m)[0]) if m.any() else 0 for m in masks])
        obs, r, term, trunc, info = venv.step(actions)
    venv.close()


def test_flanked_part_cannot_go_after_both_neighbours(env):
    a = flanked()
    assert [p.y_mm for p in a.parts] == [-20, 0, 20]
    assert successful_orders(env, a) == {(1, 0, 2), (1, 2, 0), (0, 1, 2), (2, 1, 0)}
    info = replay(env, a, (0, 2))
    assert info["failure"] == "unsupported"  # 2 does not touch 0
    obs, info = env.reset(options={"assembly": a})
    env.step(0)
    env.step(1)
    assert env.unwrapped.table.reason(0b101, 1)[0].value == "blocked"
    assert set(env.unwrapped.table.reason(0b101, 1)[1]) == {0, 2}


def test_part_beyond_reach_is_never_valid(env):
    a = Assembly((Part(L, 500, 0, 0), Part(L, 680, 0, 0), Part(L, 860, 0, 0), Part(L, 1040, 0, 0)))
    table = env.unwrapped.validity_table(a)
    far = 3
    assert a.parts[far].x_mm == 1040
    states = np.arange(1 << 4, dtype=np.int64)
    assert not table.valid_action_masks(states)[:, far].any()
    obs, info = env.reset(options={"assembly": a})
    _, r, term, _, info = env.step(far)
    assert term and info["failure"] == "unreachable"


def test_three_part_case_with_hand_listed_orders(env):
    """Long profile 0 along y; short profile 2 butting against it; bracket 1 in the corner, its standing
    leg against the long profile and its -y cheek flush on the short profile. The bracket can be gripped
    (by its cheeks) only while the short profile is absent, and needs the long profile as support; the
    short profile can be placed after the bracket with a grasp away from it. Only (0, 1, 2) works."""
    a = t_joint_with_bracket()
    assert [p.type for p in a.parts] == [asp_gym.PartType.LONG_PROFILE, asp_gym.PartType.ANGLE_BRACKET,
                                         asp_gym.PartType.SHORT_PROFILE]
    assert successful_orders(env, a) == {(0, 1, 2)}
    info = replay(env, a, (0, 2, 1))
    assert info["failure"] == "dead_end" and info["failure_detail"] == {"remaining": [1]}
    info = replay(env, a, (1,))
    assert info["failure"] == "unsupported"


def test_failure_reasons_never_raise(env):
    a = t_joint_with_bracket()
    env.reset(options={"assembly": a})
    _, r, term, _, info = env.step(6)
    assert term and info["failure"] == "not_a_part"
    env.reset(options={"assembly": a})
    env.step(0)
    _, r, term, _, info = env.step(0)
    assert term and info["failure"] == "already_placed" and r == -1.0
    # stepping a finished episode keeps reporting termination without raising
    _, r, term, _, info = env.step(1)
    assert term and r == 0.0


def test_success_info_and_observation_flags(env):
    a = t_joint_with_bracket()
    obs, info = env.reset(options={"assembly": a})
    assert obs["part_mask"].tolist() == [1, 1, 1, 0, 0, 0, 0]
    assert obs["surface_mask"].sum() == 4 + 2 + 4
    for act in (0, 1, 2):
        obs, r, term, trunc, info = env.step(act)
        assert obs["part_features"][act, 0] == 1.0
    assert term and info["is_success"] and r == 1.0 and info["placed"] == (0, 1, 2)


def test_sequence_source_and_size_check():
    a, b = flanked(), t_joint_with_bracket()
    e = gym.make(ENV_ID, assemblies=[a, b], max_parts=3)
    seen = {e.reset(seed=s)[0]["surface_mask"].sum() for s in range(10)}
    assert seen == {12, 10}
    with pytest.raises(ValueError, match="max_parts"):
        gym.make(ENV_ID, assemblies=[a], max_parts=2)


def test_workspace_features():
    e = gym.make(ENV_ID, workspace_features=True)
    obs, _ = e.reset(seed=0)
    ws = obs["part_workspace"]
    a = e.unwrapped.assembly
    assert np.allclose(ws[0, 0], np.hypot(a.parts[0].x_mm, a.parts[0].y_mm) / 1000, atol=1e-5)  # [m]
    assert e.observation_space.contains(obs)


def test_render_ansi():
    e = gym.make(ENV_ID, render_mode="ansi")
    e.reset(seed=0)
    text = e.render()
    assert "placed 0/" in text


def test_render_rgb_array():
    e = gym.make(ENV_ID, render_mode="rgb_array", render_size=(120, 160))
    e.reset(seed=0)
    f0 = e.render()
    e.step(int(np.flatnonzero(e.unwrapped.action_masks())[0]))
    f1 = e.render()
    assert f0.shape == (120, 160, 3) and f0.dtype == np.uint8
    assert f0.std() > 5  # not a blank frame
    assert not np.array_equal(f0, f1)  # the placed part and the arm moved
    e.close()


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:Your observation .* has an unconventional shape")
def test_maskable_ppo_short_run():
    from sb3_contrib import MaskablePPO

    e = gym.make(ENV_ID, max_parts=5, min_parts=3)
    model = MaskablePPO("MultiInputPolicy", e, n_steps=64, batch_size=32, n_epochs=1, seed=0, verbose=0)
    model.learn(total_timesteps=128)
    obs, info = e.reset(seed=1)
    action, _ = model.predict(obs, action_masks=e.unwrapped.action_masks())
    assert info["action_mask"][int(action)] == 1
