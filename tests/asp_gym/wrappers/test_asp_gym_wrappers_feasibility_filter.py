"""FeasibilityFilter on the real env with real scorers: the exact checker, a part-count rule, constants."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from helpers import flanked, t_joint_with_bracket
from scorers import ConstantScorer, ExactScorer, PartCountScorer

import asp_gym
import experts
from asp_gym import Assembly, Part, PartType
from asp_gym.wrappers import FeasibilityFilter

ENV_ID = "AssemblySeq-v0"
L = PartType.LONG_PROFILE
WRAPPED_WARNING = "ignore:.*is different from the unwrapped version.*:UserWarning"
SB3_SHAPE_WARNING = "ignore:Your observation .* has an unconventional shape"


def make(scorer, **kw) -> FeasibilityFilter:
    return FeasibilityFilter(gym.make(ENV_ID, **kw.pop("env", {})), scorer, **kw)


@pytest.fixture(scope="module")
def exact():
    """One exact scorer for the module (its validity tables are kept per assembly)."""
    return ExactScorer()


def test_threshold_from_the_scorer_or_a_clear_error():
    assert make(ConstantScorer(1.0, threshold=0.25)).threshold == 0.25
    assert make(ConstantScorer(1.0, threshold=0.25), threshold=2.0).threshold == 2.0
    assert make(ExactScorer()).threshold == 0.5
    with pytest.raises(ValueError, match="no `threshold` attribute; pass threshold="):
        make(PartCountScorer())
    with pytest.raises(ValueError, match="on_reject='drop' must be one of"):
        make(PartCountScorer(), threshold=0.0, on_reject="drop")
    with pytest.raises(ValueError, match="max_resamples=-1"):
        make(PartCountScorer(), threshold=0.0, max_resamples=-1)
    with pytest.raises(TypeError, match="scorer must be a callable"):
        make(0.5, threshold=0.0)


def test_resample_lets_only_passing_assemblies_through():
    f = make(PartCountScorer(), threshold=-4.0, env={"min_parts": 3, "max_parts": 7})
    sizes = []
    for ep in range(25):
        _, info = f.reset(seed=ep) if ep == 0 else f.reset()
        sizes.append(info["assembly"].num_parts)
        assert info["feasibility_score"] == -info["assembly"].num_parts
        assert info["rejected"] is False and info["resamples_exhausted"] is False
        assert "feasibility_explanation" not in info  # the scorer has no explain()
        assert f.unwrapped.assembly is info["assembly"]
    assert max(sizes) <= 4 and set(sizes) == {3, 4}
    s = f.stats()
    assert s["episodes"] == 25 and s["resamples"] > 0 and s["rejections"] == s["resamples"]
    assert s["scored"] == s["episodes"] + s["resamples"] and s["rejected_episodes"] == s["exhausted"] == 0
    assert s["rejection_rate"] == pytest.approx(s["rejections"] / s["scored"])


def test_resample_with_the_exact_scorer_gives_only_feasible_episodes(exact):
    f = make(exact, env={"min_parts": 5, "max_parts": 7})
    for ep in range(12):
        _, info = f.reset(seed=100 + ep)
        sol = experts.solve_table(f.unwrapped.table)
        assert sol.feasible and info["feasibility_score"] == 1.0 and not info["rejected"]
        why = info["feasibility_explanation"]
        assert why.feasible and why.assembly == info["assembly"]
        # the episode plays normally: the expert's first order succeeds, every step info carries the score
        for a in sol.sequence(0):
            _, r, term, trunc, info = f.step(a)
            assert info["feasibility_score"] == 1.0 and info["rejected"] is False
        assert term and info["is_success"] and r == 1.0
    assert f.resamples > 0, "5-7-part natural assemblies are often infeasible: some draws must be replaced"


def test_terminate_ends_a_rejected_episode_without_touching_the_env(exact):
    f = make(exact, on_reject="terminate", env={"min_parts": 5, "max_parts": 7})
    seen = {True: 0, False: 0}
    for seed in range(30):
        obs, info = f.reset(seed=seed)
        feasible = experts.solve_table(f.unwrapped.table).feasible
        assert info["rejected"] is (not feasible) and info["resamples"] == 0
        seen[info["rejected"]] += 1
        if info["rejected"]:
            assert info["action_mask"].tolist() == [1] * 7 and f.action_masks().tolist() == [1] * 7
            assert not info["feasibility_explanation"].feasible
            mask = f.unwrapped.action_masks()
            obs2, r, term, trunc, info2 = f.step(int(np.flatnonzero(mask)[0]))  # a valid action of the inner env
            assert (r, term, trunc) == (0.0, True, False) and info2["rejected"] is True
            assert all(np.array_equal(obs[k], obs2[k]) for k in obs) and obs2 is not obs
            assert f.unwrapped.state == 0 and f.unwrapped.placed == []  # the inner env never stepped
        else:
            assert f.action_masks().tolist() == f.unwrapped.action_masks().tolist()
        if min(seen.values()) >= 2:
            break
    assert min(seen.values()) >= 2, seen
    assert f.rejected_episodes == seen[True] and f.resamples == 0 and f.exhausted == 0


@pytest.mark.parametrize("max_resamples", [0, 3])
def test_exhausted_resamples_keep_the_last_draw_and_end_at_once(max_resamples):
    f = make(ConstantScorer(0.0, threshold=1.0), max_resamples=max_resamples)
    obs, info = f.reset(seed=4)
    assert info["rejected"] is True and info["resamples_exhausted"] is True
    assert info["resamples"] == max_resamples and f.unwrapped.assembly is info["assembly"]
    obs, r, term, trunc, info = f.step(0)
    assert (r, term, trunc) == (0.0, True, False)
    assert f.stats() == {"episodes": 1, "scored": 1 + max_resamples, "rejections": 1 + max_resamples,
                         "resamples": max_resamples, "rejected_episodes": 1, "exhausted": 1,
                         "rejection_rate": 1.0}


def test_an_explicit_assembly_is_scored_and_reported_never_replaced():
    f = make(PartCountScorer(), threshold=-3.0, max_resamples=50)
    four = Assembly((Part(L, 500, 0, 0), Part(L, 680, 0, 0), Part(L, 500, 20, 0), Part(L, 500, -20, 0)))
    _, info = f.reset(seed=0, options={"assembly": four})
    assert info["assembly"] == four and info["rejected"] is True
    assert info["resamples"] == 0 and info["resamples_exhausted"] is False and f.resamples == 0
    _, r, term, _, _ = f.step(0)
    assert term and r == 0.0
    # a passing explicit assembly plays normally
    a = t_joint_with_bracket()
    _, info = f.reset(options={"assembly": a})
    assert info["rejected"] is False and info["feasibility_score"] == -3.0
    for act in (0, 1, 2):
        _, r, term, _, info = f.step(act)
    assert term and info["is_success"] and r == 1.0
    assert f.stats()["rejected_episodes"] == 1


def _episodes(f, seed, n):
    out = [f.reset(seed=seed)[1]]
    out += [f.reset()[1] for _ in range(n - 1)]
    return [(i["assembly"], i["resamples"], i["rejected"]) for i in out]


def test_same_seed_same_episodes():
    runs = [_episodes(make(PartCountScorer(), threshold=-4.0), 11, 8) for _ in range(2)]
    assert runs[0] == runs[1]
    assert sum(r for _, r, _ in runs[0]) > 0  # the resampling stream was exercised
    assert _episodes(make(PartCountScorer(), threshold=-4.0), 12, 8) != runs[0]


def test_pickles_and_continues_identically(exact):
    f = make(exact, env={"min_parts": 5, "max_parts": 7})
    f.reset(seed=3)
    f.reset()
    g = pickle.loads(pickle.dumps(f))
    assert g.stats() == f.stats() and g.threshold == f.threshold and g.on_reject == f.on_reject
    a, b = f.reset()[1], g.reset()[1]
    assert a["assembly"] == b["assembly"] and a["resamples"] == b["resamples"]
    assert g.stats() == f.stats()


@pytest.mark.filterwarnings(WRAPPED_WARNING)
@pytest.mark.parametrize("on_reject", ["resample", "terminate"])
def test_gymnasium_check_env(exact, on_reject):
    from gymnasium.utils.env_checker import check_env

    check_env(make(exact, on_reject=on_reject, env={"min_parts": 5, "max_parts": 7}), skip_render_check=True)


@pytest.mark.filterwarnings(WRAPPED_WARNING)
def test_gymnasium_check_env_on_a_rejected_episode():
    from gymnasium.utils.env_checker import check_env

    check_env(make(ConstantScorer(0.0, threshold=1.0), max_resamples=1), skip_render_check=True)


@pytest.mark.filterwarnings(SB3_SHAPE_WARNING)
@pytest.mark.parametrize("on_reject", ["resample", "terminate"])
def test_sb3_check_env(exact, on_reject):
    from stable_baselines3.common.env_checker import check_env

    check_env(make(exact, on_reject=on_reject, env={"min_parts": 5, "max_parts": 7}), warn=True)


def test_action_masks_reach_maskable_ppo(exact):
    from sb3_contrib import MaskablePPO
    from sb3_contrib.common.maskable.utils import get_action_masks
    from stable_baselines3.common.vec_env import DummyVecEnv

    f = make(exact, env={"max_parts": 3, "assemblies": [flanked(), t_joint_with_bracket()]})
    assert f.action_masks().tolist() == [1, 1, 1]  # before the first reset, like the env
    venv = DummyVecEnv([lambda: f])
    venv.seed(0)
    venv.reset()
    assert get_action_masks(venv).tolist() == [f.unwrapped.action_masks().astype(bool).tolist()]
    model = MaskablePPO("MultiInputPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu")
    model.learn(16)
    assert f.episodes > 1 and f.rejections == 0  # both toy assemblies are feasible


def test_errors_for_an_env_without_assemblies_and_a_nan_score():
    with pytest.raises(ValueError, match="has no 'assembly' to score"):
        FeasibilityFilter(gym.make("CartPole-v1"), ConstantScorer(1.0), threshold=0.0).reset(seed=0)
    with pytest.raises(ValueError, match="returned NaN"):
        make(ConstantScorer(float("nan")), threshold=0.0).reset(seed=0)


def test_reexported():
    assert asp_gym.FeasibilityFilter is FeasibilityFilter and "FeasibilityFilter" in asp_gym.__all__


class _FailingScorer:
    """Scores 1.0, then raises on every call after the first ``ok`` ones (a scorer that breaks mid-run)."""

    threshold = 0.5

    def __init__(self, ok: int) -> None:
        self.ok = ok

    def __call__(self, assembly) -> float:
        if self.ok <= 0:
            raise RuntimeError("scorer failed")
        self.ok -= 1
        return 1.0


def test_a_reset_that_raised_leaves_the_wrapper_needing_a_reset():
    f = make(_FailingScorer(ok=1), env={"min_parts": 3, "max_parts": 7})
    f.reset(seed=0)
    with pytest.raises(RuntimeError, match="scorer failed"):
        f.reset()  # the inner env now holds a new assembly; the wrapper never reports the old one
    with pytest.raises(gym.error.ResetNeeded, match="last reset\\(\\) raised"):
        f.step(0)
    with pytest.raises(gym.error.ResetNeeded):
        f.action_masks()
    f.scorer.ok = 1
    obs, info = f.reset()
    assert f.unwrapped.assembly is info["assembly"]
    f.step(int(np.flatnonzero(info["action_mask"])[0]))  # playable again


@pytest.mark.parametrize("score, shown", [("0.9", "'0.9' (str)"), (True, "True (bool)"), (None, "None (NoneType)"),
                                          (np.bool_(True), "(bool"), (float("nan"), "NaN")])
def test_a_score_that_is_not_a_real_number_is_refused_naming_the_scorer(score, shown):
    f = make(lambda a: score, threshold=0.5)
    with pytest.raises(ValueError, match=r"the scorer test_a_score.*<lambda> returned") as info:
        f.reset(seed=0)
    assert shown in str(info.value) and "must return a real number" in str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("threshold", ["0.5", True, None])
def test_a_threshold_that_is_not_a_real_number_is_refused(threshold):
    scorer = ConstantScorer(1.0)
    if threshold is None:
        scorer.threshold = "0.5"  # a threshold attribute read from the scorer is checked the same way
    with pytest.raises(ValueError, match="threshold='0.5' \\(str\\) must be a real number|threshold=True"):
        make(scorer, threshold=threshold)


def test_numpy_scores_and_thresholds_are_real_numbers():
    f = make(lambda a: np.float32(0.75), threshold=np.float64(0.5))
    _, info = f.reset(seed=0)
    assert info["feasibility_score"] == 0.75 and info["rejected"] is False
