"""BCPolicy: planning with each head (Algorithm 1 over its step probabilities), search settings, acting in
the env, model-only planning (no simulator), and the robot a policy was trained for."""

import sys
from collections.abc import Mapping

import gymnasium as gym
import numpy as np
import pytest
import torch
from toys import algorithm1, toy_assemblies

import agents
import asp_gym  # noqa: F401  (registers AssemblySeq-v0)
from agents import BCPolicy, RobotMismatchError, SearchConfig, network_config
from agents.graph_data import AssemblyTensors, collate
from agents.model import GraphAssemblyNetwork
from agents.step_scores import HEADS
from agents.validity_model import ValidityModel, ValidityModelConfig, grasp_features
from asp_gym import AssemblyGraph


def small(variant: str = "thesis", hidden: int = 8, seed: int = 0) -> GraphAssemblyNetwork:
    torch.manual_seed(seed)
    return GraphAssemblyNetwork(network_config(variant, hidden_channels=hidden))


def small_validity(seed: int = 0) -> ValidityModel:
    torch.manual_seed(seed)
    return ValidityModel(ValidityModelConfig(hidden=16, layers=1))


def network_probs(model, tensors: AssemblyTensors, states) -> np.ndarray:
    b = collate([tensors], [0] * len(states), states, features=model.config.features)
    return model.predict_dense(b)[:, : tensors.num_parts].numpy()


@pytest.fixture(scope="module")
def env():
    e = gym.make("AssemblySeq-v0", max_parts=7, assemblies=toy_assemblies())
    yield e
    e.close()


# ------------------------------------------------------------------------------------------- planning
def test_plan_matches_algorithm1(toy_records):
    pol = BCPolicy(small("relational", 16))
    a = toy_records[3].assembly
    n = a.num_parts

    def probs(states):
        return pol.probabilities(a, states)

    lam = float(np.median(pol.probabilities(a, [0])))
    expected, visited = algorithm1(probs, n, lam)
    res = pol.plan(a, threshold=lam, max_sequences=None)
    assert {p.sequence for p in res} == set(expected) and len(res) > 0
    for p in res:
        assert p.score == pytest.approx(expected[p.sequence], abs=1e-6)
    assert res.states_evaluated == len(visited)  # memoised: each state of the tree evaluated once


def test_plan_accepts_graph_sources(toy_records, env):
    pol = BCPolicy(small())
    a = toy_records[0].assembly
    r1 = pol.plan(a, threshold=0.0)
    r2 = pol.plan(AssemblyGraph.from_assembly(a), threshold=0.0)
    r3 = pol.plan(AssemblyTensors.from_assembly(a), threshold=0.0)
    obs, _ = env.reset(options={"assembly": a})
    r4 = pol.plan(obs, threshold=0.0)
    assert [p.sequence for p in r1] == [p.sequence for p in r2] == [p.sequence for p in r3] == \
        [p.sequence for p in r4]
    assert len(r1) == 6  # threshold 0: all 3! orders


def test_fallback_thresholds_reuse_evaluations(toy_records, monkeypatch):
    import agents.step_scores as ss

    pol = BCPolicy(small())
    a = toy_records[2].assembly
    assert len(pol.plan(a, threshold=1.0)) == 0
    evaluated: list[int] = []
    call = ss._NetworkFunction.__call__
    monkeypatch.setattr(ss._NetworkFunction, "__call__", lambda self, st: (evaluated.extend(st), call(self, st))[1])
    res = pol.plan(a, threshold=1.0, fallback_thresholds=(0.0,))
    assert len(res) == 24  # threshold 0: all 4! orders
    assert res.states_evaluated == 15 and sorted(evaluated) == list(range(15))  # the initial state only once


def test_search_settings_and_overrides(toy_records):
    net, vm = small(), small_validity()
    a = toy_records[3].assembly
    pol = BCPolicy(net, search=SearchConfig(threshold=0.2, max_sequences=3))
    assert (pol.head, pol.threshold, pol.search.max_sequences) == ("network", 0.2, 3)
    assert len(pol.plan(a, threshold=0.0)) == 3 and len(pol.plan(a, threshold=0.0, max_sequences=1)) == 1
    assert len(pol.plan(a, SearchConfig(threshold=0.0, max_sequences=None))) == 24
    assert pol.search.threshold == 0.2  # plan-time changes do not stick
    other = pol.with_search(max_sequences=None)
    assert (other.head, other.threshold, other.search.max_sequences) == ("network", 0.2, None)
    both = BCPolicy(net, validity=vm)
    assert (both.head, both.threshold) == ("validity", 0.5)
    assert (both.with_search(head="network").head, both.with_search(head="network").threshold) == ("network", 0.5)
    nmv = both.with_search(head="network_min_validity")
    assert nmv.threshold == 0.05 and nmv.model is net and nmv.validity is vm
    assert both.with_search(head="network_min_validity", threshold=0.4).threshold == 0.4
    with pytest.raises(ValueError, match=r"^BCPolicy.plan: unknown option 'thresh' \(did you mean 'threshold'\?\); "
                                         r"the options are the fields of SearchConfig: head, threshold, "):
        pol.plan(a, thresh=0.3)
    with pytest.raises(ValueError, match=r"^BCPolicy.with_search: unknown option 'heads'"):
        both.with_search(heads="network")
    assert both.with_search(agents.SearchConfig(max_sequences=3)).search.max_sequences == 3
    with pytest.raises(ValueError, match="mode"):
        BCPolicy(net, mode="sample")


def test_heads_choose_the_step_probability(tmp_path, toy_records):
    net, vm = small("relational", 16), small_validity()
    a = toy_records[3].assembly
    n = a.num_parts
    states = [0, 1, 2, 5]
    pe = BCPolicy(net).probabilities(a, states)
    pv = BCPolicy(net, validity=vm).probabilities(a, states)
    pm = BCPolicy(net, validity=vm, search=SearchConfig(head="network_min_validity")).probabilities(a, states)
    np.testing.assert_allclose(pe, network_probs(net, AssemblyTensors.from_assembly(a), states), atol=1e-6)
    np.testing.assert_allclose(pv, vm.valid_probabilities(a, states))
    np.testing.assert_allclose(pm, np.minimum(pe, pv), atol=1e-7)
    np.testing.assert_allclose(BCPolicy(net, validity=vm).probabilities(a, states, head="network"), pe)
    for head in HEADS:  # the reusable per-assembly function gives the same probabilities
        pol = BCPolicy(net, validity=vm)
        f = pol.step_probabilities(a, head)
        np.testing.assert_allclose(f(states), pol.probabilities(a, states, head=head), atol=1e-7)
        np.testing.assert_allclose(f(states[:2]), pol.probabilities(a, states[:2], head=head), atol=1e-7)
    for head in HEADS:
        pol = BCPolicy(net, validity=vm, search=SearchConfig(head=head))

        def probs(st, pol=pol):
            return pol.probabilities(a, st)

        lam = float(np.median(probs([0])[0]))
        res = pol.plan(a, threshold=lam, max_sequences=None)
        assert {q.sequence for q in res} == set(algorithm1(probs, n, lam)[0])
        assert (res.forward_passes == 0) == (head == "validity")  # the validity head never runs the network
    pol = BCPolicy(net, validity=vm)
    pol.save(tmp_path / "m.pt")
    back = BCPolicy.load(tmp_path / "m.pt")
    assert back.head == "validity" and isinstance(back.validity, ValidityModel)
    np.testing.assert_allclose(back.probabilities(a, states), pv)
    with pytest.raises(ValueError, match="validity model"):
        BCPolicy(net, search=SearchConfig(head="validity"))
    with pytest.raises(ValueError, match="is not one of"):
        SearchConfig(head="both")
    with pytest.raises(ValueError, match="needs the Assembly"):
        pol.plan(AssemblyTensors.from_assembly(a))


# ------------------------------------------------------------------------------ no simulator at planning
def forbid_simulation(monkeypatch) -> list[str]:
    """Make every MuJoCo entry point and every validity-table computation raise (on the mujoco module and
    wherever asp_gym / experts / agents modules bound them by name). Returns the list of attempted calls."""
    import mujoco

    import asp_gym.envs.assembly_seq
    import asp_gym.sim.checker
    import experts.search

    attempted: list[str] = []

    def boom(name):
        def raiser(*args, **kwargs):
            attempted.append(name)
            raise AssertionError(f"the simulator was called: {name}")
        return raiser

    originals: dict[int, tuple[object, str]] = {}
    for name in dir(mujoco):
        if name.startswith(("mj_", "mjv_", "mjr_")):
            originals[id(getattr(mujoco, name))] = (getattr(mujoco, name), name)
            monkeypatch.setattr(mujoco, name, boom(f"mujoco.{name}"))
    for name in ("MjData", "Renderer"):
        originals[id(getattr(mujoco, name))] = (getattr(mujoco, name), name)
        monkeypatch.setattr(mujoco, name, boom(f"mujoco.{name}"))
    for cls, names in ((mujoco.MjModel, ("from_xml_string", "from_xml_path", "from_binary_path")),
                       (mujoco.MjSpec, ("from_file", "from_string"))):
        for name in names:
            monkeypatch.setattr(cls, name, staticmethod(boom(f"{cls.__name__}.{name}")))
    monkeypatch.setattr(mujoco.MjSpec, "compile", boom("MjSpec.compile"))
    checker = asp_gym.sim.checker.PlacementChecker
    for name in ("__init__", "table", "check_direct", "is_valid_direct"):
        monkeypatch.setattr(checker, name, boom(f"PlacementChecker.{name}"))
    monkeypatch.setattr(asp_gym.envs.assembly_seq.AssemblySeqEnv, "validity_table",
                        boom("AssemblySeqEnv.validity_table"))
    for mod, name in ((asp_gym.sim.checker, "build_validity_table"), (experts.search, "solve")):
        originals[id(getattr(mod, name))] = (getattr(mod, name), name)
    # names bound by ``from mujoco import ...`` / ``from asp_gym.sim.checker import build_validity_table``
    for modname, mod in list(sys.modules.items()):
        if mod is None or not modname.startswith(("asp_gym", "experts", "agents")):
            continue
        for attr, value in list(vars(mod).items()):
            hit = originals.get(id(value))
            if hit is not None and hit[0] is value:
                monkeypatch.setattr(mod, attr, boom(f"{modname}.{attr}"))
    monkeypatch.setattr(asp_gym, "build_validity_table", boom("asp_gym.build_validity_table"), raising=False)
    return attempted


def test_planning_with_the_learned_validity_model_calls_no_simulator(heldout_validity, monkeypatch):
    vm, _, held_out = heldout_validity
    attempted = forbid_simulation(monkeypatch)
    import mujoco

    import experts
    from asp_gym.sim.checker import PlacementChecker

    rec0 = held_out[0]
    for probe in (lambda: mujoco.MjModel.from_xml_string("<mujoco/>"), lambda: mujoco.MjSpec().compile(),
                  lambda: PlacementChecker(), lambda: experts.solve(rec0.assembly),
                  lambda: mujoco.mj_forward(None, None)):
        with pytest.raises(AssertionError, match="simulator"):
            probe()  # the guard is in place
    attempted.clear()
    pol = BCPolicy(small(), validity=vm)
    assert pol.head == "validity"
    planned = 0
    for rec in held_out:
        plans = pol.plan(rec.assembly)
        assert plans.forward_passes == 0
        assert all(rec.solution.table.is_valid_sequence(p.sequence) for p in plans), rec.index
        if rec.feasible:
            assert len(plans) >= 1, rec.index
            planned += 1
        both = pol.plan(rec.assembly, head="network_min_validity", max_sequences=1)  # network + validity model
        assert both.forward_passes >= 1
    assert planned == sum(r.feasible for r in held_out) >= 10
    assert attempted == []


# ----------------------------------------------------------------------------------------------- acting
def test_act_modes(env):
    model = small()
    for mode in ("greedy", "plan"):
        pol = BCPolicy(model, mode=mode, search=SearchConfig(threshold=0.0))
        obs, info = env.reset(seed=3)
        pol.reset()
        p = pol.probabilities(info["assembly"], [0])[0]
        a = pol.act(obs, info)
        if mode == "greedy":
            assert a == int(np.argmax(p))
        else:
            assert a == pol.plan(info["assembly"], max_sequences=1)[0].sequence[0]
    masked = BCPolicy(model, use_action_mask=True)
    res = agents.evaluate(masked, env, episodes=6, seed=0)
    assert res.invalid_rate == 0.0
    unmasked = agents.evaluate(BCPolicy(model, mode="greedy"), env, episodes=6, seed=0)
    assert unmasked.invalid_rate > 0.0  # the untrained network alone does pick invalid parts


class RecordingInfo(Mapping):
    """An info mapping that records every key looked up, and raises on ``action_mask`` if ``forbid``."""

    def __init__(self, info, forbid: bool):
        self._d = dict(info)
        self.forbid = forbid
        self.looked_up: list[str] = []

    def _touch(self, key):
        self.looked_up.append(key)
        if self.forbid and key == "action_mask":
            raise AssertionError("BCPolicy.act read info['action_mask']")

    def __getitem__(self, key):
        self._touch(key)
        return self._d[key]

    def get(self, key, default=None):
        self._touch(key)
        return self._d.get(key, default)

    def __contains__(self, key):
        self._touch(key)
        return key in self._d

    def __iter__(self):
        return iter(self._d)

    def __len__(self):
        return len(self._d)


@pytest.mark.parametrize("mode", ["plan", "greedy"])
def test_act_reads_the_action_mask_only_when_asked(env, mode):
    model = small(seed=2)
    obs, info = env.reset(seed=5)
    n = info["num_parts"]
    free = BCPolicy(model, mode=mode)
    guarded = RecordingInfo(info, forbid=True)
    a_free = free.act(obs, guarded)
    assert "action_mask" not in guarded.looked_up and "assembly" in guarded.looked_up
    # with use_action_mask=True the mask is read and obeyed: allow only a part the policy would not take
    other = next(b for b in range(n) if b != a_free)
    mask = np.zeros_like(info["action_mask"])
    mask[other] = 1
    masked = BCPolicy(model, mode=mode, use_action_mask=True)
    seen = RecordingInfo({**info, "action_mask": mask}, forbid=False)
    assert masked.act(obs, seen) == other
    assert "action_mask" in seen.looked_up


def test_relational_policy_acts_from_workspace_observations():
    pol = BCPolicy(small("relational", 16))
    env = gym.make("AssemblySeq-v0", max_parts=7, assemblies=toy_assemblies(), workspace_features=True)
    obs, info = env.reset(seed=1)
    no_assembly = {k: v for k, v in info.items() if k != "assembly"}  # only the observation to go on
    a = pol.act(obs, no_assembly)
    assert a == int(np.argmax(pol.probabilities(env.unwrapped.assembly, [0])[0]))
    plain = gym.make("AssemblySeq-v0", max_parts=7, assemblies=toy_assemblies())
    obs, info = plain.reset(seed=1)
    with pytest.raises(ValueError, match="workspace_features=True"):
        pol.act(obs, {k: v for k, v in info.items() if k != "assembly"})
    env.close()
    plain.close()


def test_policy_with_validity_model_reads_the_assembly_from_info(env):
    pol = BCPolicy(small(), validity=small_validity(), mode="plan",
                   search=SearchConfig(head="network_min_validity", threshold=0.0))
    obs, info = env.reset(seed=3)
    assert info["assembly"] is env.unwrapped.assembly
    a = pol.act(obs, info)
    assert a == pol.plan(info["assembly"], max_sequences=1)[0].sequence[0]
    res = agents.evaluate(pol, env, episodes=3, seed=0)
    assert res.episodes == 3 and sum(v["episodes"] for v in res.by_size.values()) == 3
    with pytest.raises(ValueError, match="info\\['assembly'\\]"):
        pol.act(obs, {})


# ----------------------------------------------------------------------------------------------- robot
def test_policy_knows_its_robot(offset_policy, offset_dataset, tmp_path):
    pol = offset_policy
    assert pol.robot.name == "iiwa7_offset" and tuple(pol.robot.base_pos_m) == (-0.15, 0.30, 0.0)
    assert pol.validity.robot.name == "iiwa7_offset" and pol.head == "validity"
    rec = next(r for r in offset_dataset if r.feasible and r.num_parts >= 4)
    a, states = rec.assembly, [0, 1, 3]
    # the network sees the parts in the offset robot's base frame ...
    off_t, def_t = AssemblyTensors.from_assembly(a, pol.robot), AssemblyTensors.from_assembly(a)
    assert not torch.allclose(off_t.workspace_m, def_t.workspace_m)
    p = pol.probabilities(a, states, head="network")
    np.testing.assert_allclose(p, network_probs(pol.model, off_t, states), atol=1e-6)
    assert not np.allclose(p, network_probs(pol.model, def_t, states), atol=1e-4)
    # ... and so does the validity model
    torch.testing.assert_close(pol.validity.features(a).reach, grasp_features(a, robot="iiwa7_offset").reach)
    assert not torch.allclose(pol.validity.features(a).reach, grasp_features(a).reach)
    # the checkpoint keeps the robot
    path = pol.save(tmp_path / "offset.pt")
    meta = torch.load(path, weights_only=True)["meta"]
    assert meta["robot"] == {"name": "iiwa7_offset", "base_pos_m": [-0.15, 0.30, 0.0], "base_yaw_deg": 0.0}
    back = BCPolicy.load(path)
    assert back.robot == pol.robot and back.validity.robot == pol.robot
    np.testing.assert_allclose(back.probabilities(a, states, head="network"), p)
    assert [q.sequence for q in back.plan(a)] == [q.sequence for q in pol.plan(a)]
    with pytest.raises(RobotMismatchError, match="validity model"):
        BCPolicy(pol.model, validity=small_validity(), robot="iiwa7_offset")  # a default-robot validity model


def test_robot_mismatch_is_refused(offset_policy, offset_dataset):
    pol = offset_policy
    default_env = gym.make("AssemblySeq-v0", max_parts=7)
    with pytest.raises(RobotMismatchError) as err:
        agents.evaluate(pol, default_env, episodes=1)
    msg = str(err.value)
    assert "\n" not in msg and "'iiwa7_offset'" in msg and "'iiwa7'" in msg
    assert isinstance(err.value, ValueError)
    offset_env = gym.make("AssemblySeq-v0", max_parts=7, robot="iiwa7_offset")
    recs = [r for r in offset_dataset if r.feasible][:2]
    obs, info = offset_env.reset(options={"assembly": recs[0].assembly})
    assert info["robot"] == "iiwa7_offset"
    assert 0 <= pol.act(obs, info) < recs[0].num_parts
    with pytest.raises(RobotMismatchError, match="iiwa7_offset"):
        pol.act(obs, {**info, "robot": "iiwa7"})
    res = agents.evaluate(pol, offset_env, assemblies=[r.assembly for r in recs])
    assert res.episodes == 2
    default_env.close()
    offset_env.close()


def test_train_bc_takes_the_robot_explicitly(offset_dataset):
    """A plain list of records carries no robot: ``robot=`` says which one labelled them."""
    recs = list(offset_dataset.feasible_only()[:6])
    pol = agents.train_bc(recs, network=network_config("thesis", hidden_channels=8), validity=False,
                          train=agents.TrainConfig(epochs=1, progress=False), robot="iiwa7_offset")
    assert pol.robot.name == "iiwa7_offset" and pol.head == "network"
    default = agents.train_bc(recs, network=network_config("thesis", hidden_channels=8), validity=False,
                              train=agents.TrainConfig(epochs=1, progress=False))
    assert default.robot.name == "iiwa7"


def test_act_accepts_an_env_of_the_same_moved_robot():
    from asp_gym.sim.robot import get_robot

    moved = get_robot("iiwa7").with_base((0.05, 0.0, 0.0))
    pol = BCPolicy(small(), robot=moved)
    env = gym.make("AssemblySeq-v0", max_parts=7, assemblies=toy_assemblies(), robot=moved)
    assert agents.evaluate(pol, env, episodes=1).episodes == 1
    env.close()
