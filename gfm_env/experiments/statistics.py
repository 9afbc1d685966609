"""Aggregate statistics the RL field expects: IQM, median, stratified bootstrap CIs.

The estimators of Agarwal et al., "Deep RL at the Edge of the Statistical Precipice"
(NeurIPS 2021), as their library ``rliable`` computes them. Scores are matrices
``(n_runs, n_tasks)``: a *run* is one training seed (a hand-written tuner, which has no
training, is one run), a *task* is one evaluation episode list, the same lists for
every agent.

- Point estimates: the interquartile mean (IQM: the mean of the middle 50 % of all
  run x task scores, ``scipy.stats.trim_mean(x, 0.25)``, rliable's definition) and the
  median.
- 95 % intervals: percentile intervals of the stratified bootstrap, which resamples
  runs with replacement within each task (rliable's ``StratifiedBootstrap``). An interval
  is therefore the spread over training seeds on these lists; a deterministic tuner (one
  run) gets a zero-width interval, since nothing of it is random once the lists are fixed.
- Probability of improvement P(X < Y): the chance that a run of X has the lower score
  than a run of Y on the same task, ties counting half (Mann-Whitney U / (n m)), averaged
  over tasks; its interval bootstraps both agents' runs within tasks.

Why not rliable itself: ``rliable`` 1.2.0 installs, but does not import with the current
pandas (3.x): its dependency ``arch`` 7.2.0 fails at import (``TypeError:
deprecate_kwarg() missing ... 'new_arg_name'``). The estimators are a few lines of numpy,
written here against rliable's definitions, and the bootstrap is seeded, so the same
scores give the same intervals.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy import stats

if TYPE_CHECKING:
    import pandas as pd

CONFIDENCE = 0.95
REPS = 2000
#: The fewest tasks (evaluation lists) a bootstrap over tasks is run on.
MIN_TASKS = 2


def score_matrix(frame: pd.DataFrame, metric: str, runs: str = "train_seed", tasks: str = "list_seed") -> np.ndarray:
    """One agent's scores (n_runs, n_tasks) from its result rows: ``metric`` by run and by
    task, each sorted.

    Raises:
        ValueError: A run x task cell is missing or given twice.
    """
    if frame.duplicated([runs, tasks]).any():
        raise ValueError(f"{metric}: a ({runs}, {tasks}) pair has two rows")
    table = frame.pivot(index=runs, columns=tasks, values=metric).sort_index().sort_index(axis=1)
    if table.size != len(frame):
        raise ValueError(f"{metric}: the runs and tasks do not make a full table ({len(frame)} of {table.size} cells)")
    return table.to_numpy(float)


def iqm(x: np.ndarray) -> float:
    """Interquartile mean of all entries (rliable's ``aggregate_iqm``)."""
    return float(stats.trim_mean(np.ravel(x), 0.25))


def _check(name: str, s: np.ndarray) -> np.ndarray:
    s = np.asarray(s, dtype=float)
    if s.ndim != 2 or s.size == 0 or not np.all(np.isfinite(s)):
        raise ValueError(f"scores of {name!r} must be a finite (n_runs, n_tasks) array, got shape {s.shape}")
    return s


def _resample(s: np.ndarray, rng: np.random.Generator, reps: int) -> np.ndarray:
    """``reps`` stratified bootstrap samples (reps, n_runs, n_tasks): runs drawn with
    replacement, independently per task."""
    n_runs, n_tasks = s.shape
    idx = rng.integers(n_runs, size=(reps, n_runs, n_tasks))
    return s[idx, np.arange(n_tasks)]


def _percentile_interval(values: np.ndarray) -> tuple[float, float]:
    alpha = 100 * (1 - CONFIDENCE) / 2
    lo, hi = np.percentile(values, [alpha, 100 - alpha])
    return float(lo), float(hi)


def interval_estimates(scores: dict[str, np.ndarray], reps: int = REPS, seed: int = 0
                       ) -> dict[str, dict[str, float]]:
    """IQM and median with 95 % stratified-bootstrap CIs, per agent.

    Args:
        scores: agent -> (n_runs, n_tasks) array.
        reps: Bootstrap replications.
        seed: Seed of the bootstrap (the same seed gives the same intervals).

    Returns:
        agent -> ``iqm``, ``ci_low``, ``ci_high`` (the IQM's interval), ``median``,
        ``median_ci_low``, ``median_ci_high``, ``n_runs``, ``n_tasks``.
    """
    out = {}
    for name, s in scores.items():
        s = _check(name, s)
        flat = _resample(s, np.random.default_rng(seed), reps).reshape(reps, -1)
        lo, hi = _percentile_interval(stats.trim_mean(flat, 0.25, axis=1))
        mlo, mhi = _percentile_interval(np.median(flat, axis=1))
        out[name] = {"iqm": iqm(s), "ci_low": lo, "ci_high": hi, "median": float(np.median(s)),
                     "median_ci_low": mlo, "median_ci_high": mhi, "n_runs": int(s.shape[0]),
                     "n_tasks": int(s.shape[1])}
    return out


def _p_lower(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Mean over tasks of P(a run of x is lower than a run of y), ties half; x, y are
    (..., n_runs, n_tasks) and the result has the leading shape."""
    less = (x[..., :, None, :] < y[..., None, :, :]).mean(axis=(-3, -2))
    ties = (x[..., :, None, :] == y[..., None, :, :]).mean(axis=(-3, -2))
    return np.mean(less + 0.5 * ties, axis=-1)


def probability_of_improvement(agent: np.ndarray, baseline: np.ndarray, reps: int = REPS, seed: int = 0
                               ) -> dict[str, float]:
    """P(``agent`` scores lower than ``baseline``) on the same tasks, with its 95 % CI.

    Both arrays are (n_runs, n_tasks) with the same tasks (columns); lower is better.
    """
    agent, baseline = _check("agent", agent), _check("baseline", baseline)
    if agent.shape[1] != baseline.shape[1]:
        raise ValueError(f"both score arrays need the same tasks, got {agent.shape} and {baseline.shape}")
    rng = np.random.default_rng(seed)
    lo, hi = _percentile_interval(_p_lower(_resample(agent, rng, reps), _resample(baseline, rng, reps)))
    return {"p_improve": float(_p_lower(agent, baseline)), "ci_low": lo, "ci_high": hi}


# -- replicated statistics: a two-level bootstrap over tasks and runs ---------------------------
def two_level_resample(s: np.ndarray, rng: np.random.Generator, reps: int) -> np.ndarray:
    """``reps`` two-level bootstrap samples (reps, n_runs, n_tasks): tasks (evaluation lists)
    drawn with replacement, then, within each drawn task, runs (training seeds) drawn with
    replacement. It replicates over both sources of variation: another set of lists and
    another set of seeds. With one run (a deterministic tuner) only the lists vary; with one
    list only the seeds do."""
    n_runs, n_tasks = s.shape
    tasks = rng.integers(n_tasks, size=(reps, 1, n_tasks))
    runs = rng.integers(n_runs, size=(reps, n_runs, n_tasks))
    return s[runs, tasks]


def replicated_estimates(regret: np.ndarray, reps: int = REPS, seed: int = 0) -> dict[str, float]:
    """IQM and mean of a (n_runs, n_tasks) matrix of regrets against a baseline (lower is
    better, 0 the baseline's level), and P(regret < 0), with 95 % two-level bootstrap CIs.

    Returns:
        ``iqm``, ``ci_low``, ``ci_high``, ``mean``, ``mean_ci_low``, ``mean_ci_high``,
        ``p_better`` (chance that a run beats the baseline on a list, ties half),
        ``p_ci_low``, ``p_ci_high``, ``n_runs``, ``n_tasks``, and ``has_interval`` (False
        when there is neither a second run nor a second task to resample: one number).
    """
    s = _check("regret", regret)
    sample = two_level_resample(s, np.random.default_rng(seed), reps)
    flat = sample.reshape(reps, -1)
    lo, hi = _percentile_interval(stats.trim_mean(flat, 0.25, axis=1))
    mlo, mhi = _percentile_interval(flat.mean(axis=1))
    better = (flat < 0).mean(axis=1) + 0.5 * (flat == 0).mean(axis=1)
    plo, phi = _percentile_interval(better)
    return {"iqm": iqm(s), "ci_low": lo, "ci_high": hi, "mean": float(s.mean()), "mean_ci_low": mlo,
            "mean_ci_high": mhi, "p_better": float((s < 0).mean() + 0.5 * (s == 0).mean()), "p_ci_low": plo,
            "p_ci_high": phi, "n_runs": int(s.shape[0]), "n_tasks": int(s.shape[1]),
            "has_interval": bool(s.shape[0] > 1 or s.shape[1] > 1)}


def verdict(p_low: float, p_high: float, has_interval: bool) -> str:
    """``"better"`` / ``"worse"`` with confidence (the interval of P excludes 0.5), else ``"unclear"``."""
    if not has_interval:
        return "unclear"
    if p_low > 0.5:
        return "better"
    if p_high < 0.5:
        return "worse"
    return "unclear"
