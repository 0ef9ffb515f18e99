"""agents.benchmark: the modes and their figures, the guard that model-only search reads no env table and
no MuJoCo, intervals with known answers, trainers over seeds, suites through a loader."""

import dataclasses
import functools
import json

import benchmark_policies as bp
import numpy as np
import pytest

import agents
import experts
from agents.benchmark_agents import PhasePolicy, unplaced_mask
from agents.benchmark_result import TIMING_FIELDS
from agents.benchmark_runner import benchmark, policy_kind
from agents.intervals import t_interval, wilson_interval
from agents.search_agent import DEFAULT_AGENT_SEARCH
from asp_gym.core import ValidityTable
from asp_gym.sim.checker import PlacementChecker


def test_wilson_interval_known_answer():
    # by hand, z = 1.959964: p = 0.8, n = 10, z^2 = 3.841459; denominator 1 + z^2/n = 1.3841459;
    # centre (0.8 + 0.1920729) / 1.3841459 = 0.716740; half 1.959964 * sqrt(0.016 + 0.0096036) / 1.3841459
    # = 0.226578 -> (0.490162, 0.943318), the tabulated (0.4902, 0.9433) for 8 of 10
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.490162, abs=1e-5) and hi == pytest.approx(0.943318, abs=1e-5)
    lo, hi = wilson_interval(0, 10)  # the normal approximation would give (0, 0)
    assert lo == pytest.approx(0.0, abs=1e-12) and hi == pytest.approx(3.841459 / 13.841459, abs=1e-6)
    assert wilson_interval(0, 0) is None
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(11, 10)


def test_t_interval_known_answer():
    # mean 0.6, sample sd 0.1, t_{0.975, 2} = 4.302653 -> half width 4.302653 * 0.1 / sqrt(3) = 0.248414
    mean, lo, hi = t_interval([0.5, 0.7, 0.6])
    assert mean == pytest.approx(0.6) and lo == pytest.approx(0.6 - 0.248414, abs=1e-6)
    assert hi == pytest.approx(0.6 + 0.248414, abs=1e-6)
    assert t_interval([0.3]) == (0.3, 0.3, 0.3) and t_interval([]) is None


def _first_valid_by_table(rec) -> str:
    """The outcome of FirstValidPart on a record, stepped through its validity table by hand."""
    table, state = rec.table, 0
    while state != table.full_state:
        valid = table.valid_actions(state)
        if not valid:
            return "dead_end"
        state |= valid & -valid  # the lowest valid part
    return "success"


def test_first_valid_part_greedy_figures_and_skipped_search_rows(tiny_dataset):
    res = agents.benchmark(bp.FirstValidPart(), records=tiny_dataset)
    greedy, model_only, oracle, control = res.rows
    outcomes = [_first_valid_by_table(r) for r in tiny_dataset]
    n = len(tiny_dataset)
    assert greedy.mode == "greedy" and not greedy.oracle and greedy.episodes == n
    assert greedy.success_rate == outcomes.count("success") / n
    assert greedy.dead_end_rate == outcomes.count("dead_end") / n and greedy.invalid_rate == 0.0
    assert greedy.success_ci95 == wilson_interval(outcomes.count("success"), n)
    for row in (model_only, oracle):  # no probabilities: n/a with the reason
        assert row.success_rate is None and "no probabilities" in row.skipped
    assert (oracle.oracle, oracle.mode) == (True, "oracle search")
    assert (control.agent, control.mode, control.oracle) == ("masked-random", "oracle search", True)
    feasible = sum(r.feasible for r in tiny_dataset)
    assert control.success_rate == feasible / n  # the table prunes: every feasible assembly is solved
    assert control.nodes_per_success > 0 and control.plan_ms_median <= control.plan_ms_p90
    assert "oracle: privileged" in res.markdown() and "n/a: FirstValidPart has no probabilities" in res.markdown()
    back = json.loads(res.to_json())
    assert back["rows"][3]["oracle"] is True and back["rows"][0]["success_ci95"] == list(greedy.success_ci95)
    assert back["meta"]["num_assemblies"] == {"test": n}


class _Touched(AssertionError):
    pass


@pytest.fixture
def guard(monkeypatch):
    """Makes the env's validity table and the MuJoCo checker raise while the agent of one mode acts;
    returns a function that arms it for a mode."""
    armed = {"mode": None, "on": False}

    def trip(name):
        def raiser(*args, **kwargs):
            if armed["on"]:
                raise _Touched(f"{name} used during the {armed['mode']} phase")
            return original[name](*args, **kwargs)
        return raiser

    names = ("is_valid", "valid_actions", "valid_action_list", "valid_action_masks", "reason", "is_dead_end",
             "free_variants", "first_valid_order", "is_valid_sequence")
    original = {n: getattr(ValidityTable, n) for n in names}
    for n in names:
        monkeypatch.setattr(ValidityTable, n, trip(n))
    original["checker.table"] = PlacementChecker.table
    original["checker.init"] = PlacementChecker.__init__
    monkeypatch.setattr(PlacementChecker, "table", trip("checker.table"))
    monkeypatch.setattr(PlacementChecker, "__init__", trip("checker.init"))
    act = PhasePolicy.act

    def guarded_act(self, obs, info):
        armed["on"] = self.mode == armed["mode"]
        try:
            return act(self, obs, info)
        finally:
            armed["on"] = False

    monkeypatch.setattr(PhasePolicy, "act", guarded_act)
    return lambda mode: armed.update(mode=mode)


def test_model_only_search_reads_no_env_table_nor_mujoco(tiny_dataset, guard):
    guard("model-only")
    res = benchmark(bp.FirstFreeScored(), records=tiny_dataset[:20], modes=("model-only",), control=False)
    (row,) = res.rows
    assert row.mode == "model-only search" and not row.oracle and row.episodes == 20 and row.skipped is None
    assert row.nodes_per_success is None or row.nodes_per_success > 0


def test_the_guard_trips_in_the_oracle_phase(tiny_dataset, guard):
    guard("oracle")  # positive control: the oracle search reads the env's table
    with pytest.raises(_Touched, match="during the oracle phase"):
        benchmark(bp.FirstFreeScored(), records=tiny_dataset[:5], modes=("oracle",), control=False)


def test_a_bc_policy_model_only_search_uses_its_validity_model_only(offset_policy, offset_dataset, guard):
    guard("model-only")
    unbounded = dataclasses.replace(DEFAULT_AGENT_SEARCH, time_budget_s=None)  # success not cut by the load
    res = benchmark(offset_policy, records=offset_dataset[:10], modes=("model-only", "oracle"), control=False,
                    search=unbounded)
    model_only, oracle = res.rows
    assert "learned validity model" in model_only.given and model_only.skipped is None
    assert oracle.oracle and "PRIVILEGED" in oracle.given
    assert oracle.success_rate == sum(r.feasible for r in offset_dataset[:10]) / 10
    network_only = agents.BCPolicy(offset_policy.model, robot=offset_policy.robot)  # no validity model
    (row,) = benchmark(network_only, records=offset_dataset[:4], modes=("model-only",), control=False,
                       own_threshold=0.3).rows
    assert "the steps its network gives p >= 0.3" in row.given and row.skipped is None and row.episodes == 4


def test_model_only_info_has_the_unplaced_parts_not_the_env_mask(tiny_dataset):
    seen = []

    class Recorder(bp.FirstFreeScored):
        def act(self, obs, info):
            unplaced = unplaced_mask(obs)
            seen.append((np.asarray(info["action_mask"]).tolist(), unplaced.tolist()))
            return super().act(obs, info)

    benchmark(Recorder(), records=tiny_dataset[:3], modes=("greedy",), control=False)
    assert seen and any(m != u for m, u in seen)  # greedy: the env's mask (some unplaced part is invalid)
    seen.clear()
    # model-only: the search plans the episode; where it falls back to act, the env's mask is replaced by
    # the unplaced parts of the observation (so that a MaskablePPO policy still acts)
    # (own_threshold=1: no step is allowed, so every step falls back to act)
    res = benchmark(Recorder(), records=tiny_dataset[:3], modes=("model-only",), control=False, own_threshold=1.0,
                    search=agents.SearchConfig(threshold=0.0, max_sequences=1, max_states=1))
    assert seen and all(m == u for m, u in seen) and res.rows[0].episodes == 3


def test_model_only_search_of_a_maskable_ppo_policy_acts_without_the_env_mask(tiny_dataset):
    # MaskablePPO's act needs a mask; a search that allows no step falls back to it (own_threshold=1)
    pol = agents.train_rl("maskable_ppo", tiny_dataset.feasible_only()[:8], total_timesteps=32, n_envs=2,
                          n_steps=16, batch_size=16, eval_every=0, progress=False, extractor="mlp")
    res = benchmark(pol, records=tiny_dataset[:4], modes=("model-only",), control=False, own_threshold=1.0,
                    search=agents.SearchConfig(threshold=0.0, max_sequences=1, max_states=1))
    assert res.rows[0].skipped is None and res.rows[0].episodes == 4


def test_another_robots_policy_is_skipped_with_the_reason(offset_policy, tiny_dataset):
    res = benchmark(offset_policy, records=tiny_dataset[:3], control=False)
    assert all(r.skipped and "iiwa7_offset" in r.skipped for r in res.rows)


def test_a_trainer_runs_per_seed_with_mean_and_t_interval(tiny_dataset):
    bp.CALLS.clear()
    data = {"train": tiny_dataset[:20], "val": tiny_dataset[20:30], "test": tiny_dataset[30:]}
    res = benchmark(bp.seeded_trainer, records=data, seeds=(0, 1, 2), control=False, modes=("greedy", "oracle"))
    assert bp.CALLS == [{"train": 20, "val": 10, "seed": s} for s in (0, 1, 2)]
    greedy, oracle = res.rows
    assert greedy.interval == "t over 3 training seeds" and [d["seed"] for d in greedy.per_seed] == [0, 1, 2]
    alone = [benchmark(bp.SeededScores(s), records=data["test"], modes=("greedy",), control=False).rows[0]
             for s in (0, 1, 2)]
    rates = [r.success_rate for r in alone]
    assert [d["success_rate"] for d in greedy.per_seed] == rates
    mean, lo, hi = t_interval(rates)
    assert greedy.success_rate == pytest.approx(mean)
    assert greedy.success_ci95 == pytest.approx((max(0.0, lo), min(1.0, hi)))
    assert res.meta["kind"] == "trainer" and res.meta["seeds"] == [0, 1, 2]
    assert oracle.success_rate == pytest.approx(sum(r.feasible for r in data["test"]) / len(data["test"]))


def test_suite_splits_come_from_the_loader(tiny_dataset, monkeypatch):
    asked = []

    def load(name, split, *, progress=True):
        asked.append((name, split))
        return {"train": tiny_dataset[:10], "val": tiny_dataset[10:15], "test": tiny_dataset[15:25]}[split]

    res = benchmark(bp.seeded_trainer, "flat-v0", ("test",), load=load, seeds=(4,), modes=("greedy",),
                    control=False)
    assert asked == [("flat-v0", "train"), ("flat-v0", "val"), ("flat-v0", "test")]
    assert res.meta["source"] == "suite flat-v0" and res.rows[0].episodes == 10
    asked.clear()  # the default loader is experts.load_suite, looked up at call time
    monkeypatch.setattr(experts, "load_suite", load, raising=False)
    benchmark(bp.FirstValidPart, splits=("test",), modes=("greedy",), control=False)
    assert asked == [("flat-v0", "test")]


def test_a_real_suite_split_through_experts_load_suite(tmp_path):
    # a one-split spec: the seed and hash of tests/experts/test_experts_suites.py's tiny split "b"
    config = {"min_parts": 3, "max_parts": 4, "infeasible_fraction": 0.5, "robot": "iiwa7", "shard_size": 3,
              "seed": 7_000_999}
    spec = {"format": "asp_gym.suite", "format_version": 1, "name": "tiny-v0", "asp_gym_version": "0.1.0",
            "description": "four assemblies", "splits": {"test": {"num_assemblies": 4, "config": config,
            "sha256": "1fe38cfe334da82c23619333077e77dbe907fa4dd1b92f430fe1a6edbf15cca8"}}}
    path = tmp_path / "tiny-v0.json"
    path.write_text(json.dumps(spec), encoding="utf-8")
    load = functools.partial(experts.load_suite, root=tmp_path / "cache", workers=1)
    res = benchmark(bp.FirstValidPart(), path, ("test",), load=load)
    records = experts.load_suite(path, "test", root=tmp_path / "cache", progress=False)
    greedy = res.rows[0]
    assert greedy.episodes == 4 and res.meta["source"] == f"suite {path}"
    assert greedy.success_rate == [_first_valid_by_table(r) for r in records].count("success") / 4


def test_the_figures_are_reproducible(tiny_dataset):
    def figures(res):
        return [{k: v for k, v in r.to_dict().items() if k not in TIMING_FIELDS} for r in res.rows]

    a = benchmark(bp.FirstFreeScored(), records=tiny_dataset[:15])
    b = benchmark(bp.FirstFreeScored(), records=tiny_dataset[:15])
    assert figures(a) == figures(b)


def test_user_errors_are_one_line(tiny_dataset):
    with pytest.raises(ValueError, match="agents.benchmark: unknown option 'bogus'.*fields of BenchmarkConfig"):
        benchmark(bp.FirstValidPart(), records=tiny_dataset, bogus=1)
    with pytest.raises(ValueError, match="takes 1 required arguments"):
        policy_kind(lambda x: x)
    with pytest.raises(ValueError, match="is not a policy"):
        policy_kind(42)
    with pytest.raises(ValueError, match="no split \\['val'\\]"):
        benchmark(bp.seeded_trainer, records={"train": tiny_dataset, "test": tiny_dataset})
    with pytest.raises(ValueError, match="is one split"):
        benchmark(bp.FirstValidPart(), splits=("test", "val"), records=tiny_dataset)
    with pytest.raises(ValueError, match="BenchmarkConfig.seeds"):
        agents.BenchmarkConfig(seeds=())
    assert policy_kind(bp.FirstValidPart) == "factory" and policy_kind(bp.seeded_trainer) == "trainer"
    assert policy_kind(bp.FirstValidPart()) == "policy"
