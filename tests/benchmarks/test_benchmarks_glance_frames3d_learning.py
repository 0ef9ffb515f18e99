"""The 3D learning prose of the README is computed from the figures: tiny result dicts with known verdicts."""

from __future__ import annotations

from benchmarks._glance_frames3d_learning import _learned_sentence, _networks_sentence, _whole


def _rate(x: float) -> dict:
    return {"replay": {"rate": x, "ci95": [x - 0.01, x + 0.01]}}


def _learned(cv: float, per_fold: float) -> dict:
    return {"aggregate": {"cv": {"setdep_learned": _rate(cv)}, "transfer": {"setdep_learned": _rate(per_fold)}},
            "folds": [{"train": 600}]}


def test_learned_stability_sentence_says_below_or_meets_from_the_figures():
    below = _learned_sentence(_learned(0.988, 0.88), None)
    assert "98.8% at 3-7 parts" in below and "88.0% at 8-12 parts from 600 training frames" in below
    assert "below the 90.0% target" in below
    whole = {"aggregate": {"setdep_learned": _rate(0.95)}}
    met = _learned_sentence(_learned(0.988, 0.88), whole)
    assert "95.0% fitted on the whole train split" in met
    assert "meets the 90.0% target at 8-12 parts fitted on the whole train split" in met
    assert _learned_sentence(None, whole) == ""


def test_networks_sentence_names_the_best_network_and_its_side_of_the_target():
    cv = {"aggregate": {"transfer": {"thesis": _rate(0.5), "relational": _rate(0.875)}}}
    s = _networks_sentence(cv)
    assert "87.5%" in s and "relational network" in s and "below" in s
    cv["aggregate"]["transfer"]["thesis"] = _rate(0.93)
    assert "at or above" in _networks_sentence(cv) and "thesis network" in _networks_sentence(cv)


def test_whole_train_column_reads_the_learned_file_only_for_the_learned_planner():
    full, learned = {"aggregate": {"setdep": _rate(1.0)}}, {"aggregate": {"setdep_learned": _rate(0.9)}}
    assert _whole("setdep", full, learned)["replay"]["rate"] == 1.0
    assert _whole("setdep_learned", full, learned)["replay"]["rate"] == 0.9
    assert _whole("relational", full, learned) is None


def test_winner_sentence_claims_a_win_only_where_the_intervals_part():
    from benchmarks._glance_frames3d_learning import _winner_sentence

    def agg(sd, pw, sd_ci, pw_ci, t_sd=0.943, t_pw=0.917):
        return {"aggregate": {"cv": {"setdep": {"replay": {"rate": sd, "ci95": sd_ci}},
                                     "pairwise": {"replay": {"rate": pw, "ci95": pw_ci}}},
                              "transfer": {"setdep": _rate(t_sd), "pairwise": _rate(t_pw)}}}

    close = _winner_sentence(agg(0.992, 0.994, [0.984, 0.997], [0.985, 0.997]))
    assert "within noise of the pairwise one at 3-7 parts (99.2% against 99.4%" in close
    assert "wins at 8-12 (94.3% against 91.7%)" in close
    assert "wins at 3-7 parts" in _winner_sentence(agg(0.99, 0.90, [0.98, 0.995], [0.88, 0.92]))
    assert "wins at 8-12" not in _winner_sentence(agg(0.99, 0.90, [0.98, 0.995], [0.88, 0.92], 0.8, 0.9))
