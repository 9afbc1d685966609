"""Bayesian optimisation of the droop gain from past (gain, cost) pairs: the sample-efficient
tuner the field expects beside extremum seeking.

Per environment row, after every event the tuner fits a Gaussian process to the (gain,
cost) pairs of the last ``window`` events and plays the gain that minimises the lower
confidence bound ``mu(x) - kappa sigma(x)`` over a fine grid of the range (GP-LCB, the
minimising form of Srinivas et al.'s GP-UCB, 2010). The window forgets: after a topology
switch the old pairs leave within ``window`` events, so the tuner tracks a moving optimum
as ESC does, where a GP on every pair ever seen would average the two regimes.

Why scikit-learn's ``GaussianProcessRegressor``: a 1-D problem with at most a few dozen
points needs an exact GP and nothing more; scikit-learn's is well kept, CPU-only and
deterministic, so the tuner is a deterministic function of the costs it sees, like the
ESC tuners. BoTorch would bring GPyTorch and batched acquisition machinery this problem
does not use. Kernel: a Matérn 5/2 on the action (the gain mapped onto [-1, 1]) plus
white noise, on standardised costs (``normalize_y``), its hyperparameters fixed.
"""

from __future__ import annotations

import warnings

import numpy as np

from agents.base import Agent, Observation

#: Candidate actions the acquisition is minimised over (1 % of the range apart).
GRID = np.linspace(-1.0, 1.0, 201)


class BayesianGain(Agent):
    """GP-LCB on the common droop gain, one Gaussian process per environment row.

    The first event of an episode plays ``x0``; the second plays ``x0 + probe`` (a GP on
    one point has no slope), clipped to the range; every later one the LCB minimiser.

    Args:
        x0: First gain [pu] (default: the range's midpoint).
        kappa: Exploration weight of the confidence bound (0: play the posterior mean's
            minimiser).
        window: Pairs the GP is fitted to (the most recent), >= 2.
        probe: Second gain's offset from the first, in action units (the range is 2 wide).
        length_scale: Length scale of the Matérn kernel, in action units.
        noise: Noise variance of the standardised costs (the white-noise kernel's level).
        **kwargs: As :class:`agents.base.Agent`.

    The kernel's hyperparameters are fixed, not fitted per event: like ESC's step they are
    tuned on training events (:mod:`gfm_env.experiments.hpsearch`), and a fit is then one
    Cholesky factorisation (about 1 ms) instead of an L-BFGS search (about 70 ms).
    """

    def __init__(self, x0: float | None = None, kappa: float = 1.0, window: int = 20, probe: float = 0.3,
                 length_scale: float = 0.5, noise: float = 0.1, **kwargs):
        super().__init__(**kwargs)
        lo, hi = self.mp_range
        mp0 = 0.5 * (lo + hi) if x0 is None else float(x0)
        if not (np.isfinite(mp0) and lo <= mp0 <= hi):
            raise ValueError(f"x0 must lie in mp_range {self.mp_range}, got {x0!r}")
        if not (np.isfinite(kappa) and kappa >= 0):
            raise ValueError(f"kappa must be finite and >= 0, got {kappa!r}")
        if isinstance(window, bool) or not (isinstance(window, (int, np.integer)) and window >= 2):
            raise ValueError(f"window must be an integer >= 2, got {window!r}")
        if not (np.isfinite(probe) and 0 < abs(probe) <= 2):
            raise ValueError(f"probe must be in (0, 2] action units (either sign), got {probe!r}")
        if not (np.isfinite(length_scale) and 0 < length_scale <= 10):
            raise ValueError(f"length_scale must be in (0, 10] action units, got {length_scale!r}")
        if not (np.isfinite(noise) and 0 < noise <= 10):
            raise ValueError(f"noise must be in (0, 10] (standardised cost variance), got {noise!r}")
        self.x0 = float(self.to_action(mp0))
        self.kappa, self.window, self.probe = float(kappa), int(window), float(probe)
        self.length_scale, self.noise = float(length_scale), float(noise)
        self._alloc(0)

    def _alloc(self, n: int) -> None:
        self.history: list[list[tuple[float, float]]] = [[] for _ in range(n)]
        self.last = np.zeros(n)

    def reset_rows(self, rows: np.ndarray) -> None:
        if len(self.history) != self.n:
            self._alloc(self.n)
        for i in np.flatnonzero(rows):
            self.history[i] = []
            self.last[i] = self.x0

    def act(self, obs: Observation, starts: np.ndarray) -> np.ndarray:
        for i in range(self.n):
            if starts[i]:
                continue  # the episode's first event plays x0 (set by reset_rows)
            self.history[i].append((float(self.last[i]), float(obs.J[i])))
            pairs = self.history[i][-self.window:]
            if len(pairs) == 1:
                x = self.x0 + self.probe
                self.last[i] = np.clip(x if -1.0 <= x <= 1.0 else self.x0 - self.probe, -1.0, 1.0)
            else:
                self.last[i] = self.next_action(pairs)
        return np.repeat(self.last[:, None], self.n_actions, axis=1)

    def next_action(self, pairs: list[tuple[float, float]]) -> float:
        """The LCB minimiser of a GP fitted to (action, cost) ``pairs``."""
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

        x = np.array([p[0] for p in pairs])[:, None]
        y = np.array([p[1] for p in pairs])
        kernel = ConstantKernel(1.0, "fixed") * Matern(self.length_scale, "fixed", nu=2.5) \
            + WhiteKernel(self.noise, "fixed")
        gp = GaussianProcessRegressor(kernel, normalize_y=True, optimizer=None)
        with warnings.catch_warnings():  # identical costs (a repeated event) standardise to 0/0
            warnings.simplefilter("ignore")
            gp.fit(x, y)
            mu, sigma = gp.predict(GRID[:, None], return_std=True)
        return float(GRID[int(np.argmin(np.nan_to_num(mu) - self.kappa * np.nan_to_num(sigma)))])
