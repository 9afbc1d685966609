"""Multivariable extremum seeking, for an action of any dimension (zonal, P+Q, per-GFM gains).

Both tuners see one cost per event (the J of the action applied at the previous step,
``Observation.J``), work in action units ([-1, 1] per channel; the env maps each channel
onto its own range) and keep their memory per environment row, like the scalar tuners of
:mod:`agents.esc`.

- :class:`MultiPerturbationESC`: sinusoidal-perturbation ESC with one dither frequency
  per channel (Ariyur & Krstić, *Real-Time Optimization by Extremum-Seeking Control*,
  Wiley 2003, ch. 2 and 4): the cost, high-pass filtered, is demodulated by each channel's
  own dither, so each channel's integrator follows its own gradient component. The
  frequencies are distinct and chosen so that no sum or difference of two lands on a third
  (:func:`dither_frequencies`), the condition that keeps the demodulated channels from
  picking up each other's second-order terms.
- :class:`CoordinateRelayESC`: the paper's relay (Algorithm 1, :class:`agents.esc.RelayESC`)
  applied to one channel at a time, ``dwell`` events each, cycling over the channels: the
  coordinate-wise extension of relay ESC (coordinate search with a relay line search,
  as in Salsbury's relay ESC and the cyclic-coordinate method of nonlinear programming).
"""

from __future__ import annotations

import numpy as np

from agents.base import Agent, Observation


def dither_frequencies(n: int, low: float = 0.2, high: float = 0.9, grid: int = 400) -> np.ndarray:
    """``n`` distinct dither frequencies in ``(low π, high π)`` rad/event, greedy on a grid,
    keeping every ``|ω_i ± ω_j - ω_k|`` (aliased into [0, π]) at least a separation that is
    relaxed only when ``n`` frequencies do not fit.

    Raises:
        ValueError: ``n`` < 1 or the band is empty.
    """
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"n (channels) must be a positive integer, got {n!r}")
    if not 0 < low < high < 1:
        raise ValueError(f"need 0 < low < high < 1 (fractions of π), got {low!r}, {high!r}")
    cand = np.pi * np.linspace(low, high, grid)

    def alias(w: np.ndarray) -> np.ndarray:
        w = np.mod(w, 2 * np.pi)
        return np.where(w > np.pi, 2 * np.pi - w, w)

    sep = np.pi * (high - low) / 2
    while True:
        chosen: list[float] = []
        for w in cand:
            trial = np.array([*chosen, w])
            if chosen and np.min(np.abs(np.array(chosen) - w)) < sep:
                continue
            if len(trial) >= 3:
                i, j = np.triu_indices(len(trial), 1)
                combos = np.concatenate([alias(trial[i] + trial[j]), alias(trial[i] - trial[j])])
                if np.min(np.abs(combos[:, None] - trial[None, :])) < 0.5 * sep:
                    continue
            chosen.append(float(w))
            if len(chosen) == n:
                return np.array(chosen)
        sep *= 0.8
        if sep < 1e-4:  # distinctness is all that is left
            return np.pi * np.linspace(low, high, n)


class MultiPerturbationESC(Agent):
    """Perturbation ESC with a distinct dither per channel.

    ``x_t = θ_t + a sin(ω t)`` (per channel); the cost minus its running mean is multiplied
    by each channel's dither of the previous step and integrated:
    ``θ_{t+1} = θ_t - k hp(J_t) sin(ω (t-1))``.

    Args:
        x0: Starting action per channel in [-1, 1] (scalar or one per channel; default 0.8,
            the scalar tuners' 90 % of the range).
        amplitude: Dither amplitude in action units.
        gain: Integrator gain [action units per unit J].
        hp: Running-mean factor of the high-pass filter (0 < hp < 1).
        frequencies: Dither frequencies [rad/event], one per channel (default
            :func:`dither_frequencies`).
        channels: Dithered channels (default ``n_actions``); :class:`agents.esc.PerturbationESC`
            dithers one and applies it to every action.
        n_actions: The env's action size.
    """

    def __init__(self, x0: float | np.ndarray = 0.8, amplitude: float = 0.1, gain: float = 0.02, hp: float = 0.5,
                 frequencies: np.ndarray | None = None, channels: int | None = None, **kwargs):
        super().__init__(**kwargs)
        c = self.channels = self.n_actions if channels is None else channels
        self.x0 = np.broadcast_to(np.asarray(x0, dtype=float), (c,)).copy()
        if np.any(np.abs(self.x0) > 1):
            raise ValueError(f"x0 must lie in [-1, 1] (action units), got {x0!r}")
        if not 0 < amplitude < 1:
            raise ValueError(f"amplitude must be in (0, 1) action units, got {amplitude!r}")
        if not 0 < hp < 1:
            raise ValueError(f"hp must be in (0, 1), got {hp!r}")
        self.w = dither_frequencies(c) if frequencies is None else np.asarray(frequencies, dtype=float)
        if self.w.shape != (c,) or len(set(self.w.tolist())) != c or np.any((self.w <= 0) | (self.w >= np.pi)):
            raise ValueError(f"frequencies must be {c} distinct values in (0, π) rad/event, got {frequencies!r}")
        self.a, self.k, self.hp = amplitude, gain, hp
        self._alloc(0)

    def _alloc(self, n: int) -> None:
        self.theta = np.zeros((n, self.channels))
        self.t = np.zeros(n)
        self.J_mean = np.full(n, np.nan)

    def reset_rows(self, rows: np.ndarray) -> None:
        if len(self.t) != self.n:
            self._alloc(self.n)
        self.theta[rows] = self.x0
        self.t[rows] = 0.0
        self.J_mean[rows] = np.nan

    def act(self, obs: Observation, starts: np.ndarray) -> np.ndarray:
        live = ~starts
        J = obs.J
        first = live & np.isnan(self.J_mean)
        self.J_mean[first] = J[first]
        hp = np.where(live, J - np.nan_to_num(self.J_mean), 0.0)
        demod = np.sin(self.w[None, :] * (self.t[:, None] - 1.0))
        step = self.k * hp[:, None] * demod
        self.theta[live] = np.clip(self.theta[live] - step[live], -1.0 + self.a, 1.0 - self.a)
        self.J_mean[live] = self.hp * self.J_mean[live] + (1 - self.hp) * J[live]
        x = self.theta + self.a * np.sin(self.w[None, :] * self.t[:, None])
        self.t += 1.0
        return x


class CoordinateRelayESC(Agent):
    """The paper's relay ESC on one channel at a time, cycling over the channels.

    Per event, with the cost J_t of the action just applied, the active channel c does
    one relay iteration (turn when the cost rose and the dwell since the last turn is at
    least ``d_lim``; step ``K`` = ``step_fraction`` of its range); after ``dwell`` events
    the next channel becomes active with its relay's direction kept and its dwell counter
    reset (the first comparison on a channel compares with another channel's move).

    Args:
        x0: Starting action per channel in [-1, 1] (scalar or one per channel; default 0.8).
        step_fraction: K as a fraction of each channel's range (paper: 1/10).
        d_lim: Dwell before the relay may turn again [events] (paper: 1).
        dwell: Events per channel before moving to the next.
        n_actions: Channels.
    """

    def __init__(self, x0: float | np.ndarray = 0.8, step_fraction: float = 0.1, d_lim: int = 1, dwell: int = 4,
                 **kwargs):
        super().__init__(**kwargs)
        c = self.n_actions
        self.x0 = np.broadcast_to(np.asarray(x0, dtype=float), (c,)).copy()
        if np.any(np.abs(self.x0) > 1):
            raise ValueError(f"x0 must lie in [-1, 1] (action units), got {x0!r}")
        if not 0 < step_fraction <= 1:
            raise ValueError(f"step_fraction must be in (0, 1], got {step_fraction!r}")
        for name, value, low in (("d_lim", d_lim, 0), ("dwell", dwell, 1)):
            if isinstance(value, bool) or not (isinstance(value, (int, np.integer)) and value >= low):
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        self.K, self.d_lim, self.dwell = 2.0 * step_fraction, int(d_lim), int(dwell)
        self._alloc(0)

    def _alloc(self, n: int) -> None:
        c = self.n_actions
        self.x = np.zeros((n, c))
        self.eps = np.ones((n, c))
        self.d = np.zeros(n)
        self.J_prev = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)

    def reset_rows(self, rows: np.ndarray) -> None:
        if len(self.d) != self.n:
            self._alloc(self.n)
        self.x[rows] = self.x0
        self.eps[rows] = 1.0
        self.d[rows] = 0.0
        self.J_prev[rows] = 0.0
        self.steps[rows] = 0

    def active(self) -> np.ndarray:
        """Index of the active channel of each row."""
        return (self.steps // self.dwell) % self.n_actions

    def act(self, obs: Observation, starts: np.ndarray) -> np.ndarray:
        live = np.flatnonzero(~starts)
        if len(live):
            J = obs.J[live]
            ch = self.active()[live]
            turn = (J - self.J_prev[live] > 0) & (self.d[live] >= self.d_lim)
            self.eps[live[turn], ch[turn]] *= -1.0
            self.d[live[turn]] = 0.0
            self.x[live, ch] = np.clip(self.x[live, ch] + self.eps[live, ch] * self.K, -1.0, 1.0)
            self.d[live] += 1.0
            self.J_prev[live] = J
            self.steps[live] += 1
            switched = live[self.steps[live] % self.dwell == 0]
            self.d[switched] = 0.0
        return self.x.copy()
