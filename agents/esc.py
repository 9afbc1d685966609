"""Extremum-seeking tuners: the paper's relay ESC and two variants from the literature.

All work in action units (the env maps [-1, 1] onto the gain range) and see one cost per
event: the J of the gain applied at the previous step (``Observation.J``).
"""

from __future__ import annotations

import numpy as np

from agents.base import Agent, Observation
from agents.mimo import MultiPerturbationESC


class RelayESC(Agent):
    """The paper's Algorithm 1 (relay extremum seeking, Salsbury et al.).

    Per event t, with the cost J_t of the gain just applied::

        g_t = J_t - J_{t-1}
        if g_t > 0 and d_t >= d_lim:  ε = -ε, d = 0       # the cost rose: turn round
        x_t = clip(x_{t-1} + ε K, x_min, x_max)
        d_t = d_{t-1} + Δt

    with K = Δt (x_max - x_min) / 10 (10 % of the range per event), Δt = 1 event, d_lim =
    1 sample, ε_0 = +1, J_0 = 0 (the first comparison cannot turn the relay since d_0 = 0).

    At a bound the gain is clipped; if the relay keeps pushing outwards and the event is
    repeatable, J stops changing (g = 0), so the relay never turns and the gain stays at
    the bound: exactly the paper's algorithm, which is why ``x0`` defaults inside the
    range (90 % of it, near the heuristic high gain 0.0235) rather than on a bound.

    Args:
        x0: Starting gain [pu] (default x_min + 0.9 (x_max - x_min)).
        step_fraction: K as a fraction of the range (paper: 1/10).
        d_lim: Dwell before the relay may turn again [events] (paper: 1).
        mp_range: The env's gain range [pu].
    """

    def __init__(self, x0: float | None = None, step_fraction: float = 0.1, d_lim: int = 1, **kwargs):
        super().__init__(**kwargs)
        lo, hi = self.mp_range
        self.x0 = lo + 0.9 * (hi - lo) if x0 is None else float(x0)
        if not lo <= self.x0 <= hi:
            raise ValueError(f"x0 must lie in mp_range {self.mp_range}, got {x0!r}")
        if not 0 < step_fraction <= 1:
            raise ValueError(f"step_fraction must be in (0, 1], got {step_fraction!r}")
        if not (isinstance(d_lim, (int, np.integer)) and d_lim >= 0):
            raise ValueError(f"d_lim must be an integer >= 0, got {d_lim!r}")
        self.step_fraction, self.d_lim = step_fraction, int(d_lim)
        self.K = step_fraction * 2.0  # in action units: the range [-1, 1] has width 2
        self._alloc(0)

    def _alloc(self, n: int) -> None:
        self.x = np.zeros(n)
        self.eps = np.ones(n)
        self.d = np.zeros(n)
        self.J_prev = np.zeros(n)

    def reset_rows(self, rows: np.ndarray) -> None:
        if len(self.x) != self.n:
            self._alloc(self.n)
        self.x[rows] = self.to_action(self.x0)
        self.eps[rows] = 1.0
        self.d[rows] = 0.0
        self.J_prev[rows] = 0.0

    def _update(self, J: np.ndarray, live: np.ndarray) -> np.ndarray:
        """One relay iteration on the rows in ``live``; returns where the relay turned."""
        g = J - self.J_prev
        turn = live & (g > 0) & (self.d >= self.d_lim)
        self.eps[turn] *= -1.0
        self.d[turn] = 0.0
        self.x[live] = np.clip(self.x[live] + self.eps[live] * self.step(live), -1.0, 1.0)
        self.d[live] += 1.0
        self.J_prev[live] = J[live]
        return turn

    def step(self, live: np.ndarray) -> np.ndarray:
        return np.full(int(live.sum()), self.K)

    def act(self, obs: Observation, starts: np.ndarray) -> np.ndarray:
        # The first step of an episode applies x0; every later one has a new J to act on.
        self._update(obs.J, ~starts)
        return np.repeat(self.x[:, None], self.n_actions, axis=1)


class AdaptiveRelayESC(RelayESC):
    """Relay ESC whose step shrinks at each reversal and resets on a regime change.

    Near the optimum the plain relay oscillates with amplitude ~K; halving K at each
    turn (down to ``min_fraction`` of the range) shrinks that limit cycle. A cost jump
    larger than ``reset_jump`` times the recent cost level, bigger than the last step
    could explain, signals a new regime (a topology switch): K returns to its start so
    the relay can travel again (the paper cites Salsbury's adaptive gains for this).

    Args:
        shrink: Factor on K at each reversal.
        min_fraction: Smallest K as a fraction of the range.
        reset_jump: Relative cost change that counts as a regime change.
        **kwargs: As :class:`RelayESC`.
    """

    def __init__(self, shrink: float = 0.5, min_fraction: float = 0.01, reset_jump: float = 0.1, **kwargs):
        super().__init__(**kwargs)
        if not 0 < shrink <= 1:
            raise ValueError(f"shrink must be in (0, 1], got {shrink!r}")
        self.shrink, self.K_min, self.reset_jump = shrink, 2.0 * min_fraction, reset_jump

    def _alloc(self, n: int) -> None:
        super()._alloc(n)
        self.k_row = np.full(n, self.K)

    def reset_rows(self, rows: np.ndarray) -> None:
        super().reset_rows(rows)
        self.k_row[rows] = self.K

    def step(self, live: np.ndarray) -> np.ndarray:
        return self.k_row[live]

    def act(self, obs: Observation, starts: np.ndarray) -> np.ndarray:
        live = ~starts
        J = obs.J
        jump = live & (self.J_prev > 0) & (np.abs(J - self.J_prev) > self.reset_jump * self.J_prev) \
            & (self.k_row < self.K)
        self.k_row[jump] = self.K
        turn = self._update(J, live)
        shrink = turn & ~jump
        self.k_row[shrink] = np.maximum(self.k_row[shrink] * self.shrink, self.K_min)
        return np.repeat(self.x[:, None], self.n_actions, axis=1)


class PerturbationESC(MultiPerturbationESC):
    """Classic perturbation-based (sinusoidal dither) extremum seeking, one event per sample.

    ``x_t = θ_t + a sin(ω t)``; the cost is high-pass filtered (minus its running mean),
    demodulated by the dither and integrated: ``θ_{t+1} = θ_t - k hp(J_t) sin(ω (t-1))``.
    It is :class:`agents.mimo.MultiPerturbationESC` with one channel, applied to every action.

    Args:
        x0: Starting gain [pu] (default 90 % of the range, as :class:`RelayESC`).
        amplitude: Dither amplitude in action units.
        period: Dither period [events] (>= 3).
        gain: Integrator gain [action units per unit J].
        hp: Running-mean factor of the high-pass filter (0 < hp < 1).
    """

    def __init__(self, x0: float | None = None, amplitude: float = 0.1, period: int = 4, gain: float = 0.02,
                 hp: float = 0.5, **kwargs):
        if period < 3:
            raise ValueError(f"period must be >= 3 events, got {period!r}")
        super().__init__(amplitude=amplitude, gain=gain, hp=hp, frequencies=np.array([2 * np.pi / period]),
                         channels=1, **kwargs)
        lo, hi = self.mp_range
        mp0 = lo + 0.9 * (hi - lo) if x0 is None else float(x0)
        if not lo <= mp0 <= hi:
            raise ValueError(f"x0 must lie in mp_range {self.mp_range}, got {x0!r}")
        self.x0 = np.array([self.to_action(mp0)])

    def act(self, obs: Observation, starts: np.ndarray) -> np.ndarray:
        return np.repeat(super().act(obs, starts), self.n_actions, axis=1)
