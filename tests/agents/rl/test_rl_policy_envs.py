"""A trained RL policy acts on any ``AssemblySeq-v0`` env of its robot, not only on one made with its training
options: the workspace and geometry inputs are computed from ``info["assembly"]`` and the policy's robot,
other padding sizes are padded or cut, and another robot is refused in one line."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from toys import make_record, synthetic_table, toy_assemblies

import agents
import asp_gym  # noqa: F401  (registers AssemblySeq-v0)
from agents import RobotMismatchError
from agents.graph_data import state_of_obs
from agents.rl import RLConfig, RLPolicy, train_rl
from asp_gym.envs.assembly_seq import AssemblySeqEnv

TINY = RLConfig(total_timesteps=64, n_envs=2, n_steps=16, batch_size=16, n_epochs=1, buffer_size=200,
                learning_starts=16, train_freq=4, target_update_interval=32, eval_every=0, eval_episodes=None,
                progress=False)
"""RLConfig's defaults (graph extractor, workspace inputs, ...) at a tiny budget."""
COMBOS = [(algo, extractor) for extractor in ("graph", "mlp") for algo in ("maskable_ppo", "ppo", "dqn")]


@pytest.fixture(scope="module")
def records():
    return [make_record(a, synthetic_table(a, 10 * i + k)) for k in range(2) for i, a in enumerate(toy_assemblies())]


@pytest.fixture(scope="module")
def policies(records):
    """One tiny-budget policy per algorithm and extractor, trained once for the module."""
    cache: dict[tuple[str, str], RLPolicy] = {}

    def get(algo: str, extractor: str, **changes) -> RLPolicy:
        key = (algo, extractor, *sorted(changes.items()))
        if key not in cache:
            cache[key] = train_rl(algo, records[:4], extractor=extractor,
                                  config=dataclasses.replace(TINY, **changes))
        return cache[key]

    return get


def _same_walk(policy: RLPolicy, trained_env, other_env, assembly) -> int:
    """Step both envs with the policy's actions on ``trained_env``; at every step the policy must choose the
    same action and give the same probabilities on ``other_env``. Returns the steps compared."""
    o1, i1 = trained_env.reset(options={"assembly": assembly})
    o2, i2 = other_env.reset(options={"assembly": assembly})
    steps = 0
    while True:
        a = policy.act(o1, i1)
        assert policy.act(o2, i2) == a
        states = [state_of_obs(o1), 0]
        real = np.asarray(o1["part_mask"]).astype(bool)
        m1 = np.stack([np.asarray(i1["action_mask"]).astype(bool), real])
        m2 = np.zeros((2, len(o2["part_mask"])), bool)
        k = min(m1.shape[1], m2.shape[1])
        m2[:, :k] = m1[:, :k]
        p1 = policy.probabilities(o1, states, m1)
        p2 = policy.probabilities(o2, states, m2, info=i2)
        assert p2.shape == (2, len(o2["part_mask"]))
        np.testing.assert_array_equal(p1[:, :k], p2[:, :k])
        steps += 1
        o1, _, t1, _, i1 = trained_env.step(a)
        o2, _, t2, _, i2 = other_env.step(a)
        assert t1 == t2
        if t1:
            return steps


def _rates(stats) -> tuple[float, float, float, float]:
    return stats.success_rate, stats.dead_end_rate, stats.invalid_rate, stats.mean_steps


@pytest.mark.parametrize("algo,extractor", COMBOS)
def test_acts_identically_on_a_plain_env(policies, records, algo, extractor):
    """Same actions, probabilities and evaluation on ``gym.make("AssemblySeq-v0", assemblies=...)`` (no
    workspace inputs) as on an env with the training options (before: KeyError 'part_workspace')."""
    pol = policies(algo, extractor)
    assert pol.env_options["workspace_features"] is True  # the defaults read the part positions
    trained = AssemblySeqEnv(**pol.env_options, assemblies=records)
    plain = gym.make("AssemblySeq-v0", assemblies=records)
    assert "part_workspace" not in plain.observation_space.spaces
    assert sum(_same_walk(pol, trained, plain.unwrapped, r) for r in records) >= len(records)
    s1 = agents.evaluate(pol, trained, assemblies=records)
    s2 = agents.evaluate(pol, plain, assemblies=records)
    assert _rates(s2) == _rates(s1) and s2.episodes == len(records)
    if algo == "maskable_ppo":
        assert s2.invalid_rate == 0.0


@pytest.fixture(scope="module")
def generator_envs():
    """``gym.make("AssemblySeq-v0", **options)`` kept per options (their MuJoCo tables are cached)."""
    cache: dict[tuple, gym.Env] = {}

    def get(**options) -> gym.Env:
        key = tuple(sorted(options.items()))
        if key not in cache:
            cache[key] = gym.make("AssemblySeq-v0", **options)
        return cache[key]

    return get


@pytest.mark.parametrize("algo,extractor", COMBOS)
def test_acts_on_the_generator_env(policies, generator_envs, algo, extractor):
    """``gym.make("AssemblySeq-v0")`` (generated assemblies, MuJoCo tables): the same episodes as the
    generator env with the training options (the same seeds give the same assemblies)."""
    pol = policies(algo, extractor)
    s1 = agents.evaluate(pol, generator_envs(**pol.env_options), episodes=2, seed=5)
    s2 = agents.evaluate(pol, generator_envs(), episodes=2, seed=5)
    assert s2.episodes == 2 and _rates(s2) == _rates(s1)


def test_acts_on_a_dataset_env_of_its_robot(policies, tiny_dataset):
    """An env over a real expert dataset (default robot), with and without the training options."""
    pol = policies("maskable_ppo", "graph")
    items = tiny_dataset.records[:12]
    plain = gym.make("AssemblySeq-v0", assemblies=tiny_dataset)
    trained = gym.make("AssemblySeq-v0", assemblies=tiny_dataset, **pol.env_options)
    s1 = agents.evaluate(pol, trained, assemblies=items)
    s2 = agents.evaluate(pol, plain, assemblies=items)
    assert s2.episodes == len(items) and _rates(s2) == _rates(s1) and s2.invalid_rate == 0.0
    for rec in items[:3]:
        _same_walk(pol, trained.unwrapped, plain.unwrapped, rec)


def test_search_agent_on_plain_envs(policies, records, tiny_dataset):
    pol = policies("maskable_ppo", "graph")
    for env, kw in ((gym.make("AssemblySeq-v0", assemblies=records), {"assemblies": records}),
                    (gym.make("AssemblySeq-v0", assemblies=tiny_dataset), {"assemblies": tiny_dataset.records[:6]}),
                    (gym.make("AssemblySeq-v0"), {"episodes": 2})):
        stats = agents.evaluate(agents.SearchAgent(pol, agents.TableMask.from_env(env)), env, **kw)
        assert stats.invalid_rate == 0.0


def test_other_padding_sizes(policies, records):
    """Envs with more or fewer part slots than the training env (max_parts): the model's slots are padded
    or cut, the actions and probabilities stay those of the training env (an unmasked policy whose choice
    is a slot the env lacks chooses among the slots it has); an assembly larger than the model's
    max_parts is refused in one line."""
    for algo, extractor in COMBOS:
        pol = policies(algo, extractor)
        trained = AssemblySeqEnv(**pol.env_options, assemblies=records)
        wide = AssemblySeqEnv(max_parts=9, assemblies=records)
        narrow = AssemblySeqEnv(max_parts=4, assemblies=records)
        for r in records:
            _same_walk(pol, trained, wide, r)
            if pol.masked or extractor == "graph":  # never a padding slot
                _same_walk(pol, trained, narrow, r)
            o1, i1 = trained.reset(options={"assembly": r})
            o2, i2 = narrow.reset(options={"assembly": r})
            a1, a2 = pol.act(o1, i1), pol.act(o2, i2)
            assert a2 == a1 if a1 < 4 else 0 <= a2 < 4
    few = [r for r in records if r.num_parts == 3]
    small = train_rl("maskable_ppo", few, extractor="mlp", env_kwargs={"max_parts": 3},
                     config=dataclasses.replace(TINY, total_timesteps=16))
    assert small.env_options["max_parts"] == 3
    big = [r for r in records if r.num_parts == 4][0]
    obs, info = AssemblySeqEnv(assemblies=records).reset(options={"assembly": big})
    with pytest.raises(ValueError) as exc:
        small.act(obs, info)
    assert str(exc.value) == ("RLPolicy: the assembly has 4 parts, but this policy was trained with max_parts=3 "
                              "(its action space); train it with env_kwargs max_parts=4 or more to act on it")


def test_inputs_it_does_not_read_are_dropped(policies, records):
    """An MLP policy trained without workspace inputs acts on an env that has them (before: KeyError)."""
    pol = policies("ppo", "mlp", workspace_features=False)
    assert "part_workspace" not in pol.model.observation_space.spaces
    lean = AssemblySeqEnv(assemblies=records)
    rich = AssemblySeqEnv(assemblies=records, workspace_features=True, geometry_features=True)
    for r in records:
        _same_walk(pol, lean, rich, r)


def test_missing_inputs_without_an_assembly_are_refused_in_one_line(policies, records):
    """Without ``info["assembly"]`` the workspace cannot be computed: one line naming the env option. The
    face geometry alone is rebuilt from ``part_workspace`` (an env with workspace_features only)."""
    pol = policies("maskable_ppo", "graph")
    obs, info = gym.make("AssemblySeq-v0", assemblies=records).reset(seed=0)
    lean_info = {"action_mask": info["action_mask"]}
    with pytest.raises(ValueError) as exc:
        pol.act(obs, lean_info)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("RLPolicy: the observation lacks ['part_workspace', ")
    assert "make the env with geometry_features=True and workspace_features=True" in msg
    with pytest.raises(ValueError, match="make the env with geometry_features=True and workspace"):
        pol.probabilities(obs)
    trained = AssemblySeqEnv(**pol.env_options, assemblies=records)
    half = AssemblySeqEnv(workspace_features=True, assemblies=records)
    for r in records:
        o1, i1 = trained.reset(options={"assembly": r})
        o2, i2 = half.reset(options={"assembly": r})
        assert pol.act(o2, {"action_mask": i2["action_mask"]}) == pol.act(o1, i1)
        np.testing.assert_allclose(pol.probabilities(o2), pol.probabilities(o1), atol=1e-6)
    wrong = [r for r in records if r.assembly != info["assembly"]][0].assembly
    with pytest.raises(ValueError, match=r"^RLPolicy: info\['assembly'\] \(\d parts\) is not the assembly of the "
                                         r"observation"):
        pol.act(obs, dict(info, assembly=wrong))


def test_another_robot_is_refused_in_one_line(policies, offset_dataset):
    """A policy of the default robot on an env of ``iiwa7_offset``: ``act`` (info['robot']), ``evaluate`` and
    ``observation`` refuse it in one line (before: ``act`` acted, on the other robot's workspace inputs)."""
    pol = policies("maskable_ppo", "graph")
    env = gym.make("AssemblySeq-v0", assemblies=offset_dataset, **pol.env_options)
    obs, info = env.reset(seed=0)
    assert info["robot"] == "iiwa7_offset"
    for call in (lambda: pol.act(obs, info), lambda: agents.evaluate(pol, env, episodes=1),
                 lambda: pol.probabilities(obs, info=info)):
        with pytest.raises(RobotMismatchError) as exc:
            call()
        msg = str(exc.value)
        assert "\n" not in msg and msg.startswith("this RL policy was trained for robot 'iiwa7' (base at (0.0, 0.0")
        assert "but the env uses 'iiwa7_offset' (base at (-0.15, 0.3" in msg and "--robot iiwa7_offset" in msg


def test_load_messages_name_the_file_once(tmp_path):
    """Item 11: 'no such RL policy file file' / 'not a RL policy file file'."""
    with pytest.raises(FileNotFoundError) as exc:
        RLPolicy.load(tmp_path / "missing.pt")
    assert str(exc.value) == f"{tmp_path / 'missing.pt'}: no such RL policy file"
    with pytest.raises(ValueError) as exc:
        RLPolicy.load(tmp_path)
    assert str(exc.value) == f"{tmp_path}: is a directory, not an RL policy file"
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError) as exc:
        RLPolicy.load(tmp_path / "junk.pt")
    assert "file file" not in str(exc.value) and "not a readable asp_gym.rl RL policy: not a torch.save file" in str(exc.value)
