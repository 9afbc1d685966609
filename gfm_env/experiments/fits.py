"""A constant gain fitted to training events, and what its fit is worth: bootstrap intervals over
training episodes, how many events the fit needs, and a check on fresh events.

The benchmark's baselines (the tuned constant, the per-topology constant) are fits: the
gain with the lowest total J over the training events. A fit on too few events is noise
(600 events put it anywhere in 0.0074-0.0107 pu), so every fit carries its own interval:

- :func:`fitted_gain`: the minimiser of a total-cost curve known at some gains (the grid
  and a golden-section search's points): the vertex of the parabola through the lowest
  point and its two neighbours, kept between them;
- :func:`bootstrap_fit`: the fitted gain and the training score (mean J per event at the
  fitted gain) over bootstrap resamples of the training *episodes* (a lane's events share
  its topology switches, so the episode is the unit that is resampled);
- :func:`settling`: the interval of the fitted gain when the fit has ``n`` episodes, for
  growing ``n``: how many events it takes to settle within a tolerance;
- :func:`beaten_on_fresh_events`: on episodes the fit never saw, the gains that beat the
  fitted one with confidence (a paired comparison per episode, Bonferroni over the gains
  tried); a fit that is noise is beaten there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import stats

#: Bootstrap resamples of a fit.
FIT_REPS = 2000
#: The half-width [pu] within which a fitted gain counts as settled.
SETTLED_PU = 0.0005


def fitted_gain(gains: np.ndarray, totals: np.ndarray) -> np.ndarray:
    """The minimiser of each row of ``totals`` (..., G), known at the increasing ``gains`` (G,).

    The vertex of the parabola through the lowest point and its two neighbours (unequal
    spacing allowed), clipped to the neighbours; the end itself when the lowest point is
    an end of the range.
    """
    gains = np.asarray(gains, dtype=float)
    totals = np.asarray(totals, dtype=float)
    k = np.argmin(totals, axis=-1)
    inner = np.clip(k, 1, len(gains) - 2)
    x0, x1, x2 = gains[inner - 1], gains[inner], gains[inner + 1]
    y0, y1, y2 = (np.take_along_axis(totals, (inner + d)[..., None], -1)[..., 0] for d in (-1, 0, 1))
    num = (x1 - x0) ** 2 * (y1 - y2) - (x1 - x2) ** 2 * (y1 - y0)
    den = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0)
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(den != 0, x1 - 0.5 * num / den, x1)
    vertex = np.clip(vertex, x0, x2)
    return np.where((k == 0) | (k == len(gains) - 1), gains[k], vertex)


def bootstrap_fit(gains: np.ndarray, per_lane: np.ndarray, events: np.ndarray, mp: float, reps: int = FIT_REPS,
                  seed: int = 0, size: int | None = None, fit_on: np.ndarray | None = None) -> dict[str, float]:
    """Percentile 95 % intervals of a fit over resampled training episodes.

    Args:
        gains: The gains the costs are known at, increasing (G,) [pu].
        per_lane: Each training episode's total J at those gains (L, G).
        events: Each episode's number of events in the fit (L,).
        mp: The fitted gain (one of ``gains``) whose training score is reported [pu].
        reps: Resamples.
        seed: The resampling generator's seed.
        size: Episodes per resample (default L: the fit's own interval; fewer: the
            interval a fit on that many episodes would have).
        fit_on: Which of ``gains`` a resample is re-fitted on (G,) bool, default all: the
            gains the fit itself used (the grid points, not a vertex evaluated after it),
            so the interval is the interval of the fit's own estimator.

    Returns:
        ``mp_ci_low``/``mp_ci_high`` (the fitted gain) and ``J_mean_ci_low``/``J_mean_ci_high``
        (the mean J per event at ``mp``).
    """
    per_lane, events = np.asarray(per_lane, dtype=float), np.asarray(events, dtype=float)
    rng = np.random.default_rng(seed)
    draw = rng.integers(0, len(per_lane), (reps, size or len(per_lane)))
    totals = per_lane[draw].sum(axis=1)
    counts = events[draw].sum(axis=1)
    at = int(np.flatnonzero(np.asarray(gains) == mp)[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        score = totals[:, at] / counts
    on = np.ones(len(gains), dtype=bool) if fit_on is None else np.asarray(fit_on, dtype=bool)
    lo, hi = np.quantile(fitted_gain(np.asarray(gains)[on], totals[:, on]), [0.025, 0.975])
    j_lo, j_hi = np.nanquantile(score, [0.025, 0.975])
    return {"mp_ci_low": float(lo), "mp_ci_high": float(hi), "J_mean_ci_low": float(j_lo),
            "J_mean_ci_high": float(j_hi)}


def settling(gains: np.ndarray, per_lane: np.ndarray, events: np.ndarray, mp: float, sizes: Sequence[int],
             reps: int = FIT_REPS, seed: int = 0, fit_on: np.ndarray | None = None) -> list[dict[str, float]]:
    """The fitted gain's interval for fits on each of ``sizes`` episodes (resampled from these)."""
    rows = []
    for n in sizes:
        fit = bootstrap_fit(gains, per_lane, events, mp, reps, seed, size=int(n), fit_on=fit_on)
        rows.append({"n_lanes": int(n), "n_events": float(np.mean(events) * n), "mp_ci_low": fit["mp_ci_low"],
                     "mp_ci_high": fit["mp_ci_high"], "half_width": 0.5 * (fit["mp_ci_high"] - fit["mp_ci_low"])})
    return rows


def settling_sizes(n_lanes: int, first: int = 10) -> list[int]:
    """Doubling episode counts from ``first`` up to ``n_lanes`` (which ends the list)."""
    sizes, n = [], first
    while n < n_lanes:
        sizes.append(n)
        n *= 2
    return [*sizes, n_lanes]


def beaten_on_fresh_events(gains: np.ndarray, per_lane: np.ndarray, mp: float, alpha: float = 0.05
                           ) -> list[tuple[float, float, float]]:
    """The gains that beat ``mp`` with confidence on fresh episodes.

    A paired comparison: per episode, ΣJ at a gain minus ΣJ at ``mp``; a gain beats ``mp``
    when the one-sided upper ``1 - alpha / (G - 1)`` bound of the mean difference is below
    zero (normal approximation, Bonferroni over the ``G - 1`` other gains tried).

    Args:
        gains: The gains tried, ``mp`` among them (G,) [pu].
        per_lane: Each fresh episode's ΣJ at those gains (M, G).
        mp: The fitted gain [pu].
        alpha: Family-wise error rate.

    Returns:
        ``(gain, mean difference per episode, its upper bound)`` of each gain that beats ``mp``.
    """
    gains, per_lane = np.asarray(gains, dtype=float), np.asarray(per_lane, dtype=float)
    at = int(np.flatnonzero(gains == mp)[0])
    diff = per_lane - per_lane[:, [at]]
    mean = diff.mean(axis=0)
    se = diff.std(axis=0, ddof=1) / np.sqrt(len(diff))
    upper = mean + stats.norm.ppf(1.0 - alpha / max(1, len(gains) - 1)) * se
    return [(float(g), float(m), float(u)) for g, m, u in zip(gains, mean, upper) if u < 0.0]


__all__ = ["FIT_REPS", "SETTLED_PU", "fitted_gain", "bootstrap_fit", "settling", "settling_sizes",
           "beaten_on_fresh_events"]
