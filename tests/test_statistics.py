"""The benchmark's statistics against hand-computed values (rliable's definitions)."""

import numpy as np
import pytest

from gfm_env.experiments.statistics import interval_estimates, iqm, probability_of_improvement


def test_iqm_is_the_mean_of_the_middle_half():
    x = np.array([[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 100.0]])
    assert iqm(x) == pytest.approx(np.mean([2.0, 3.0, 4.0, 5.0]))


def test_intervals_cover_the_point_and_are_reproducible():
    rng = np.random.default_rng(1)
    scores = {"a": rng.normal(10.0, 1.0, size=(5, 10)), "tuner": rng.normal(12.0, 1.0, size=(1, 10))}
    est = interval_estimates(scores, reps=500, seed=3)
    assert est == interval_estimates(scores, reps=500, seed=3)
    a = est["a"]
    assert a["ci_low"] <= a["iqm"] <= a["ci_high"] and a["ci_low"] < a["ci_high"]
    assert a["median_ci_low"] <= a["median"] <= a["median_ci_high"]
    assert (a["n_runs"], a["n_tasks"]) == (5, 10)
    t = est["tuner"]  # one run: nothing to resample over runs
    assert t["ci_low"] == t["iqm"] == t["ci_high"]


def test_probability_of_improvement():
    base = np.full((1, 4), 10.0)
    assert probability_of_improvement(np.full((5, 4), 1.0), base, reps=200)["p_improve"] == 1.0
    assert probability_of_improvement(np.full((5, 4), 20.0), base, reps=200)["p_improve"] == 0.0
    assert probability_of_improvement(np.full((5, 4), 10.0), base, reps=200)["p_improve"] == 0.5  # ties count half
    mixed = np.array([[1.0, 20.0, 1.0, 20.0]] * 3)
    p = probability_of_improvement(mixed, base, reps=200)
    assert p["p_improve"] == 0.5 and p["ci_low"] <= 0.5 <= p["ci_high"]


def test_bad_scores_are_refused():
    with pytest.raises(ValueError, match="finite"):
        interval_estimates({"a": np.array([[1.0, np.nan]])})
    with pytest.raises(ValueError, match="same tasks"):
        probability_of_improvement(np.ones((2, 3)), np.ones((2, 4)))
