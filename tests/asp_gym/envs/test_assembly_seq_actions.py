"""What ``AssemblySeq-v0.step`` accepts as an action (issue 10): integers only, never a silent coercion."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from helpers import t_joint_with_bracket

import asp_gym  # noqa: F401


@pytest.fixture(scope="module")
def env():
    e = gym.make("AssemblySeq-v0", max_parts=4).unwrapped
    yield e
    e.close()


def _first_step(env, action):
    env.reset(options={"assembly": t_joint_with_bracket()})
    return env.step(action)


@pytest.mark.parametrize("action", [0, np.int64(0), np.int32(0), np.uint8(0), np.array(0), np.array(0, np.int16),
                                    np.arange(3)[0]], ids=lambda a: f"{type(a).__name__}")
def test_integer_actions_act_like_python_ints(env, action):
    _, reward, terminated, _, info = _first_step(env, action)
    assert (info["placed"], info["failure"], reward, terminated) == ((0,), None, 0.0, False)


@pytest.mark.parametrize("action", [-0.5, 1.7, 1.0, "1", True, np.bool_(True), np.array([1]), np.array([[0]]),
                                    np.array(1.0), np.float32(1), None, [1], 1 + 0j],
                         ids=lambda a: f"{type(a).__name__}-{a!r}"[:30])
def test_other_actions_are_refused_and_change_nothing(env, action):
    # issue 10: step(-0.5) placed part 0, step(1.7), step("1") and step(True) were coerced, and
    # np.array([1]) gave a raw TypeError from int()
    env.reset(options={"assembly": t_joint_with_bracket()})
    with pytest.raises(TypeError, match=r"^action .*: expected an integer part index in \[0, 4\) \(a Python int or "
                                        r"a NumPy integer scalar\)$") as exc:
        env.step(action)
    assert f"({type(action).__name__})" in str(exc.value)
    assert env.state == 0 and env.placed == []
    _, _, _, _, info = env.step(0)  # the episode goes on
    assert info["placed"] == (0,)


@pytest.mark.parametrize("action", [-1, 4, 10 ** 30, np.int64(-3)])
def test_integers_outside_the_action_space_are_refused(env, action):
    with pytest.raises(ValueError, match=r"outside the action space Discrete\(4\)"):
        _first_step(env, action)


def test_padding_indices_inside_the_space_still_terminate(env):
    _, reward, terminated, _, info = _first_step(env, 3)  # a 3-part assembly in a 4-slot space
    assert terminated and info["failure"] == "not_a_part" and reward == -1.0


def test_sb3_vector_env_actions_keep_working():
    from stable_baselines3.common.vec_env import DummyVecEnv

    vec = DummyVecEnv([lambda: gym.make("AssemblySeq-v0", max_parts=4,
                                        assemblies=[t_joint_with_bracket()])])
    vec.reset()
    _, rewards, dones, infos = vec.step(np.array([0]))  # SB3 hands the env an np.int64 per env
    assert infos[0]["placed"] == (0,) and not dones[0]
    vec.close()
