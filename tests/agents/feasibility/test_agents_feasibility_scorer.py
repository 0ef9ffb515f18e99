"""``agents.fit_feasibility`` and ``FeasibilityScorer`` on a real tiny dataset: every method fits, scores
finitely, saves and loads to identical scores; errors say what is wrong; a filtered env end to end."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from conftest import HELDOUT_VALIDITY_CONFIG

import agents
from agents import BCPolicy, FeasibilityConfig, FeasibilityScorer, ValidityModelConfig, fit_feasibility
from agents.feasibility import FlowConfig, SetSizeConfig

TINY_FLOW = FlowConfig(num_layers=2, hidden=16, epochs=4, patience=4)


@pytest.fixture(scope="module")
def tiny_policy(heldout_validity):
    """A one-epoch thesis network with the held-out validity model, both trained on the same 47 records."""
    _, train, _ = heldout_validity
    net = agents.train_bc(train, network="thesis", validity=False, epochs=1, seed=0,
                          train=agents.TrainConfig(progress=False))
    return BCPolicy(net.model, validity=heldout_validity[0])


@pytest.fixture(scope="module")
def fitted(heldout_validity, tiny_policy):
    """Every method on the policy's training records, with the threshold from the 13 held-out ones."""
    _, train, held = heldout_validity
    out = {}
    for name, ch in {"validity": {"method": "validity"},
                     "flow[validity]": {"method": "flow", "vectors": "validity"},
                     "ocsvm[validity]": {"method": "ocsvm", "vectors": "validity"},
                     "flow[latent, relational]": {"method": "flow", "vectors": "latent"},
                     "ocsvm[latent, relational]": {"method": "ocsvm", "vectors": "latent"},
                     "set_size[single, relational]": {"method": "set_size"}}.items():
        out[name] = fit_feasibility(train, policy=tiny_policy, val_records=held, flow=TINY_FLOW, seed=0, **ch)
    return out


NAMES = ["validity", "flow[validity]", "ocsvm[validity]", "flow[latent, relational]", "ocsvm[latent, relational]",
         "set_size[single, relational]"]


@pytest.mark.parametrize("name", NAMES)
def test_every_method_scores_finitely_and_keeps_its_validation_share(fitted, tiny_dataset, name):
    scorer = fitted[name]
    assert scorer.name == name
    s = scorer.scores([r.assembly for r in tiny_dataset])
    assert s.shape == (len(tiny_dataset),) and np.isfinite(s).all() and np.isfinite(scorer.threshold)
    assert isinstance(scorer.predict(tiny_dataset[0].assembly), bool)
    # batched vs alone: the network's float32 latents differ by ~1e-5 between a padded batch and one graph,
    # which a one-class SVM decision near 0 keeps as an absolute error: compare on the scale of the scores
    assert scorer(tiny_dataset[0].assembly) == pytest.approx(s[0], rel=1e-3, abs=max(1e-6, 0.02 * float(np.ptp(s))))
    v = scorer.threshold_info["validation"]
    assert v["feasible_kept"] >= scorer.config.keep_rate  # the quantile rule, by construction


@pytest.mark.parametrize("name", NAMES)
def test_scorers_save_load_and_score_identically(fitted, tiny_dataset, tmp_path, name):
    scorer = fitted[name]
    path = scorer.save(tmp_path / "sub" / "scorer.pt")
    again = FeasibilityScorer.load(path)
    a = [r.assembly for r in tiny_dataset[:12]]
    np.testing.assert_array_equal(again.scores(a), scorer.scores(a))
    assert again.threshold == scorer.threshold and again.config == scorer.config
    assert again.robot.name == scorer.robot.name
    assert not list(tmp_path.rglob("*.tmp"))


def _flat_layout(config: dict, **old: object) -> dict:
    """A FeasibilityConfig dict as the first (flat) layout wrote it: no vectors / ocsvm / set_size, but
    input, ocsvm_nu and binary at the top."""
    flat = {k: v for k, v in config.items() if k not in ("vectors", "ocsvm", "set_size")}
    return {**flat, "input": config["vectors"], "ocsvm_nu": config["ocsvm"]["nu"],
            "binary": config["set_size"]["binary"], **old}


@pytest.mark.parametrize(("name", "old", "expect"), [
    ("ocsvm[latent, relational]", {"ocsvm_nu": 0.3}, {"vectors": "latent", "ocsvm": {"nu": 0.3}}),
    ("flow[validity]", {}, {"vectors": "validity"}),
    ("set_size[single, relational]", {"binary": True}, {"set_size": {"binary": True}}),
])
def test_a_checkpoint_of_the_flat_config_layout_still_loads(fitted, tiny_dataset, tmp_path, name, old, expect):
    import torch

    scorer = fitted[name]
    path = scorer.save(tmp_path / "flat.pt")
    payload = torch.load(path, weights_only=True)
    payload["config"] = _flat_layout(scorer.config.to_dict(), **old)
    assert "vectors" not in payload["config"] and "input" in payload["config"]
    torch.save(payload, path)  # what a scorer saved before the nested layout looks like
    back = FeasibilityScorer.load(path)
    assert back.config == FeasibilityConfig.from_dict({**scorer.config.to_dict(), **expect})
    assert back.name == (scorer.name if name != "set_size[single, relational]" else "set_size[binary, relational]")
    a = [r.assembly for r in tiny_dataset[:6]]
    np.testing.assert_array_equal(back.scores(a), scorer.scores(a))


def test_validity_score_is_the_planners_best_sequence_score(fitted, tiny_policy, tiny_dataset):
    scorer = fitted["validity"]
    for rec in tiny_dataset[:10]:
        plans = tiny_policy.plan(rec.assembly, head="validity", threshold=0.0, max_sequences=1)
        assert scorer(rec.assembly) == pytest.approx(plans[0].score if plans else 0.0)


def test_set_size_score_is_the_network_planners_best_sequence_score(fitted, tiny_dataset):
    scorer = fitted["set_size[single, relational]"]
    policy = BCPolicy(scorer.network, robot=scorer.robot)
    for rec in tiny_dataset[:8]:
        plans = policy.plan(rec.assembly, head="network", threshold=0.0, max_sequences=1)
        assert scorer(rec.assembly) == pytest.approx(plans[0].score)


def test_validity_scorer_explains_with_its_predicted_table(fitted, tiny_dataset):
    scorer = fitted["validity"]
    rec = next(r for r in tiny_dataset if not r.feasible)
    exp = scorer.explain(rec.assembly)
    assert exp is not None and isinstance(exp.text, str) and exp.text
    assert fitted["flow[latent, relational]"].explain(rec.assembly) is None


def test_flow_log_likelihood_parts_add_up(fitted, tiny_dataset):
    parts = fitted["flow[validity]"].log_likelihood_parts([r.assembly for r in tiny_dataset[:8]])
    np.testing.assert_allclose(parts["total"], parts["base"] + parts["logdet"])
    with pytest.raises(ValueError, match="has no flow"):
        fitted["validity"].log_likelihood_parts([tiny_dataset[0].assembly])


def test_fit_trains_what_it_needs_without_a_policy(tiny_dataset):
    """The binary set-size baseline trains its network on infeasible initial states too."""
    scorer = fit_feasibility(tiny_dataset, "set_size", set_size={"binary": True}, network="thesis", bc_epochs=1,
                             seed=0)
    assert scorer.train_info["network"]["binary"] is True and scorer.train_info["train_infeasible"] > 0
    quick = {**HELDOUT_VALIDITY_CONFIG, "min_steps": 200}
    vm = fit_feasibility(tiny_dataset, validity_model=ValidityModelConfig(**quick), seed=0)
    assert vm.method == "validity" and isinstance(vm.train_info["validity_model"], dict)


def test_mixed_rule_picks_the_best_balanced_threshold(heldout_validity, tiny_policy):
    _, train, held = heldout_validity
    scorer = fit_feasibility(train, policy=tiny_policy, val_records=held, threshold_rule="mixed", seed=0)
    assert scorer.threshold_info["rule"] == "mixed" and scorer.train_info["val_infeasible"] > 0
    assert 0.0 <= scorer.threshold_info["validation"]["balanced_accuracy"] <= 1.0


def test_fit_errors_say_what_is_wrong(tiny_dataset, heldout_validity, tiny_policy, offset_policy):
    feasible = tiny_dataset.feasible_only()
    held = heldout_validity[2]
    with pytest.raises(ValueError, match=r"set_size.binary=True needs infeasible records"):
        fit_feasibility(feasible, "set_size", set_size=SetSizeConfig(binary=True), policy=tiny_policy,
                        val_records=held)
    with pytest.raises(ValueError, match="needs infeasible validation records"):
        fit_feasibility(feasible, policy=tiny_policy, val_records=[r for r in held if r.feasible],
                        threshold_rule="mixed")
    with pytest.raises(ValueError, match="need feasible records"):
        fit_feasibility(tiny_dataset.infeasible_only(), policy=tiny_policy, val_records=held)
    with pytest.raises(ValueError, match="set_size.final_stability=True needs frames3d records"):
        fit_feasibility(tiny_dataset, "set_size", set_size={"final_stability": True}, network="thesis", bc_epochs=1)
    with pytest.raises(ValueError, match=r"^fit_feasibility: unknown option 'keep' \(did you mean 'keep_rate'\?\); "
                                         r"the options are the fields of FeasibilityConfig: method, vectors, "):
        fit_feasibility(tiny_dataset, policy=tiny_policy, keep=0.9)
    with pytest.raises(ValueError, match=r"^fit_feasibility, ocsvm: unknown option 'n' \(did you mean 'nu'\?\)"):
        fit_feasibility(tiny_dataset, "ocsvm", policy=tiny_policy, ocsvm={"n": 0.2})
    with pytest.raises(ValueError, match=r"fit_feasibility: unknown option 'input'"):  # renamed: vectors
        fit_feasibility(tiny_dataset, "flow", policy=tiny_policy, input="latent")
    with pytest.raises(agents.RobotMismatchError):
        fit_feasibility(tiny_dataset, policy=offset_policy, val_records=held)


def test_load_refuses_what_is_not_a_scorer(tmp_path, tiny_policy):
    with pytest.raises(FileNotFoundError, match="no such feasibility scorer"):
        FeasibilityScorer.load(tmp_path / "missing.pt")
    policy_file = tiny_policy.save(tmp_path / "policy.pt")
    with pytest.raises(ValueError, match="policy checkpoint"):
        FeasibilityScorer.load(policy_file)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00not a torch file")
    with pytest.raises(ValueError, match="junk.pt"):
        FeasibilityScorer.load(junk)


class _Payload:
    ran = False

    def __reduce__(self):
        return (_mark_ran, ())


def _mark_ran():
    _Payload.ran = True
    return {}


def test_load_never_runs_pickled_code(tmp_path):
    path = tmp_path / "evil.pt"
    path.write_bytes(pickle.dumps(_Payload()))
    with pytest.raises(ValueError, match="evil.pt"):
        FeasibilityScorer.load(path)
    assert _Payload.ran is False


def test_end_to_end_tiny_dataset_to_filtered_env(fitted, tiny_dataset):
    """A fitted scorer plugs into the wrapper: rejected episodes are never played, the rest play."""
    import gymnasium as gym

    from asp_gym.wrappers import FeasibilityFilter

    scorer = fitted["validity"]
    env = FeasibilityFilter(gym.make("AssemblySeq-v0", assemblies=[r.assembly for r in tiny_dataset]), scorer,
                            on_reject="resample", max_resamples=50)
    _, info = env.reset(seed=0)
    for _ in range(10):
        assert info["feasibility_score"] >= scorer.threshold or info["resamples_exhausted"]
        done = False
        while not done:
            mask = info["action_mask"]
            _, _, term, trunc, info = env.step(int(np.flatnonzero(mask)[0]))
            done = term or trunc
        _, info = env.reset()
    assert env.stats()["episodes"] == 11
    env.close()


def test_scores_refuse_a_dataset_of_another_robot(offset_dataset):
    from random_validity import random_validity

    scorer = FeasibilityScorer(agents.FeasibilityConfig(), 0.5, validity=random_validity(0))  # for iiwa7
    with pytest.raises(agents.RobotMismatchError, match="fitted for robot 'iiwa7'.*'iiwa7_offset'"):
        scorer.scores(offset_dataset)
    with pytest.raises(agents.RobotMismatchError, match="'iiwa7_offset'"):
        scorer.scores([r.assembly for r in offset_dataset], robot="iiwa7_offset")
    ok = scorer.scores(offset_dataset, robot="iiwa7")  # the caller vouches for the robot
    np.testing.assert_array_equal(ok, scorer.scores([r.assembly for r in offset_dataset]))


def test_scores_take_records_and_name_what_they_expected(tiny_dataset):
    from random_validity import random_validity

    scorer = FeasibilityScorer(agents.FeasibilityConfig(), 0.5, validity=random_validity(0))
    np.testing.assert_array_equal(scorer.scores(tiny_dataset[:5]), scorer.scores([r.assembly for r in tiny_dataset[:5]]))
    with pytest.raises(TypeError, match=r"item 1 is a int; expected an asp_gym Assembly \(or Assembly3D\) or a record"):
        scorer.scores([tiny_dataset[0].assembly, 7])
    with pytest.raises(TypeError, match="got one Assembly; call scorer"):
        scorer.scores(tiny_dataset[0].assembly)


@pytest.mark.parametrize("threshold", ["0.5", True, float("nan")])
def test_scorer_threshold_must_be_a_real_number(threshold):
    from random_validity import random_validity

    with pytest.raises(ValueError, match="threshold=.* must be a real number"):
        FeasibilityScorer(agents.FeasibilityConfig(), threshold, validity=random_validity(0))


def test_scorer_budget_is_saved_and_checked(tmp_path):
    from random_validity import random_validity

    scorer = FeasibilityScorer(agents.FeasibilityConfig(), 0.5, validity=random_validity(0), max_states=123)
    assert FeasibilityScorer.load(scorer.save(tmp_path / "s.pt")).max_states == 123
    with pytest.raises(ValueError, match="max_states=0 must be an integer"):
        FeasibilityScorer(agents.FeasibilityConfig(), 0.5, validity=random_validity(0), max_states=0)


@pytest.mark.parametrize("records, match", [
    ([1, 2], r"records\[0\] is a int; expected an expert record with \.assembly"),
    (5, "records is a int; expected expert records"),
])
def test_fit_says_what_records_it_expected(records, match):
    with pytest.raises(TypeError, match=match) as info:
        fit_feasibility(records)
    assert "\n" not in str(info.value)


def test_fit_on_infeasible_records_only_says_so(tiny_dataset):
    with pytest.raises(ValueError, match=r"all \d+ are infeasible.*--infeasible-fraction below 1"):
        fit_feasibility(tiny_dataset.infeasible_only())
