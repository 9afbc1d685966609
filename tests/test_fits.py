"""The constants' fit and its bootstrap (gfm_env.experiments.fits) on costs whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from gfm_env.experiments.fits import bootstrap_fit, fitted_gain, settling, settling_sizes


def _lanes(n: int, seed: int = 0, best: float = 0.0096) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Episodes whose total J is a parabola around ``best`` with noise, known at grid gains."""
    rng = np.random.default_rng(seed)
    grid = np.linspace(0.003, 0.022, 21)
    per_lane = 1e6 * (grid - best) ** 2 + 1400.0 + rng.normal(0.0, 30.0, (n, len(grid)))
    return grid, per_lane, np.full(n, 60.0)


def test_the_vertex_of_a_parabola_is_found_between_grid_points():
    grid = np.linspace(0.003, 0.022, 21)
    assert fitted_gain(grid, (grid - 0.0101) ** 2) == pytest.approx(0.0101, abs=1e-12)
    assert fitted_gain(grid, -grid) == 0.022  # the minimum at an end stays at the end
    assert fitted_gain(grid, grid) == 0.003


def test_the_interval_is_the_fits_own_when_the_fitted_gain_was_evaluated_too():
    """A column for the fitted gain itself (evaluated after the fit) must not change the
    estimator the resamples use: the point estimate lies inside its interval."""
    grid, per_lane, events = _lanes(200)
    mp = float(fitted_gain(grid, per_lane.sum(axis=0)))
    at_mp = 1e6 * (mp - 0.0096) ** 2 + 1400.0 + np.random.default_rng(1).normal(0.0, 30.0, len(per_lane))
    order = np.argsort(np.append(grid, mp))
    gains = np.append(grid, mp)[order]
    table = np.column_stack([per_lane, at_mp])[:, order]
    on_grid = np.isin(gains, grid)
    fit = bootstrap_fit(gains, table, events, mp, fit_on=on_grid)
    assert fit["mp_ci_low"] <= mp <= fit["mp_ci_high"]
    grid_only = bootstrap_fit(grid, per_lane, events, float(grid[7]))  # the same resamples, without the column
    assert (fit["mp_ci_low"], fit["mp_ci_high"]) == (grid_only["mp_ci_low"], grid_only["mp_ci_high"])
    assert fit["J_mean_ci_low"] <= at_mp.sum() / events.sum() <= fit["J_mean_ci_high"]


def test_the_interval_narrows_as_the_fit_gets_more_episodes():
    grid, per_lane, events = _lanes(400)
    rows = settling(grid, per_lane, events, float(grid[7]), settling_sizes(400))
    assert [r["n_lanes"] for r in rows] == [10, 20, 40, 80, 160, 320, 400]
    widths = [r["half_width"] for r in rows]
    assert widths[-1] < widths[0] / 3
    assert all(r["mp_ci_low"] <= 0.0096 + 3e-4 and r["mp_ci_high"] >= 0.0096 - 3e-4 for r in rows)
