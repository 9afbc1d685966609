"""A batched Dormand-Prince 5(4) integrator that knows nothing about power systems.

All B rows of the batch share one step size (chosen from the worst row's error), so one
derivative call advances every event: the batch is a single array operation. A row whose
state turns non-finite or that a caller-supplied check flags is frozen ("dead"): its
derivative is no longer used, it leaves the error norm, and the other rows go on.

Output is sampled on a fixed grid with the method's 4th-order dense output (the same
interpolant as SciPy's ``RK45``), so results do not depend on where steps fall.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

# Dormand-Prince 5(4) tableau.
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
DP_A = [
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
]
DP_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
DP_E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
# Dense output: y(t + θh) = y + h Σ_j (K.T @ DP_P)[:, j] θ^(j+1).
DP_P = np.array([
    [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0, 0, 0, 0],
    [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
])

Rhs = Callable[[float, np.ndarray], np.ndarray]


@dataclass
class SolverStats:
    """Work counters of one integration.

    Attributes:
        n_steps: Accepted steps.
        n_rejected: Rejected steps.
        n_fev: Derivative calls (each over the whole batch).
    """

    n_steps: int = 0
    n_rejected: int = 0
    n_fev: int = 0


@dataclass
class SolverState:
    """What carries over from one integration segment to the next.

    Attributes:
        t: Time [s].
        y: States (B, n).
        alive: Rows still integrated (B,).
        t_fail: Time each dead row was frozen [s] (inf while alive).
        h: Step size to try next [s].
    """

    t: float
    y: np.ndarray
    alive: np.ndarray
    t_fail: np.ndarray
    h: float


def dopri5_segment(
    f: Rhs,
    state: SolverState,
    t_end: float,
    t_out: np.ndarray,
    out: Callable[[int, np.ndarray], None],
    *,
    rtol: float,
    atol: float,
    fixed_step: float | None = None,
    is_bad: Callable[[np.ndarray], np.ndarray] | None = None,
    h_min: float = 1e-7,
    max_steps: int = 200_000,
    stats: SolverStats | None = None,
) -> SolverState:
    """Integrate ``dy/dt = f(t, y)`` from ``state.t`` to ``t_end``.

    Args:
        f: Derivative of the whole batch, (B, n) -> (B, n).
        state: Start of the segment (modified copy returned).
        t_end: End of the segment [s].
        t_out: Output times; those in (state.t, t_end] (and state.t itself when it equals
            t_out[0]) are reported through ``out``.
        out: Called as ``out(k, y)`` with the state at ``t_out[k]``.
        rtol, atol: Error tolerances (RMS norm over states, max over live rows).
        fixed_step: If set, take steps of this size (shortened to hit ``t_end``) with no
            error control.
        is_bad: Returns a (B,) mask of rows to freeze given the new states.
        h_min: Smallest step [s]; a step at h_min is accepted whatever its error.
        max_steps: Cap on steps in the segment (a hang guard).
        stats: Counters to update.

    Returns:
        The state at ``t_end``.
    """
    stats = stats if stats is not None else SolverStats()
    t, y, alive, t_fail = state.t, state.y.copy(), state.alive.copy(), state.t_fail.copy()
    h = fixed_step if fixed_step is not None else state.h
    k_out = int(np.searchsorted(t_out, t, side="left"))
    if k_out < len(t_out) and t_out[k_out] == t:
        out(k_out, y)
        k_out += 1
    K = np.empty((7, *y.shape))
    K[0] = _masked(f(t, y), alive)
    stats.n_fev += 1
    steps = 0
    while t < t_end - 1e-12 * max(1.0, abs(t_end)):
        steps += 1
        if steps > max_steps:
            raise RuntimeError(f"integrator exceeded max_steps={max_steps} in [{state.t}, {t_end}] s")
        h = min(h, t_end - t)
        for s in range(1, 6):
            dy = sum(a * K[j] for j, a in enumerate(DP_A[s]) if a != 0.0)
            K[s] = _masked(f(t + _C[s] * h, y + h * dy), alive)
        y_new = y + h * np.tensordot(DP_B[:6], K[:6], axes=1)
        K[6] = _masked(f(t + h, y_new), alive)
        stats.n_fev += 6
        finite = np.all(np.isfinite(y_new), axis=1) & np.all(np.isfinite(K[6]), axis=1)
        if fixed_step is None:
            scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
            err_rows = np.sqrt(np.mean((h * np.tensordot(DP_E, K, axes=1) / scale) ** 2, axis=1))
            err_rows = np.where(alive & finite, err_rows, 0.0)
            err = float(np.max(err_rows)) if np.any(alive) else 0.0
            if err > 1.0 and h > h_min:
                stats.n_rejected += 1
                h = max(h_min, h * max(0.2, 0.9 * err ** -0.2))
                continue
            # A step forced through at h_min (a switching instant of a limiter) is kept;
            # divergence is judged by the state (``finite``, ``is_bad``), not the error.
        newly_dead = alive & ~finite
        if is_bad is not None:
            newly_dead |= alive & finite & is_bad(y_new)
        y_new[~alive | newly_dead] = y[~alive | newly_dead]
        Q = None
        while k_out < len(t_out) and t_out[k_out] <= t + h + 1e-12:
            theta = (t_out[k_out] - t) / h
            if Q is None:
                Q = np.tensordot(DP_P.T, K, axes=1)  # (4, B, n), once per step
            powers = theta ** np.arange(1, 5)
            y_k = y + h * np.tensordot(powers, Q, axes=1)
            y_k[~alive | newly_dead] = np.nan
            out(k_out, y_k)
            k_out += 1
        alive &= ~newly_dead
        t_fail[newly_dead] = t + h
        t, y = t + h, y_new
        K[0] = _masked(K[6], alive)
        stats.n_steps += 1
        if fixed_step is None:
            h = h * (10.0 if err == 0.0 else min(10.0, 0.9 * err ** -0.2))
        else:
            h = fixed_step
    return SolverState(t=t_end, y=y, alive=alive, t_fail=t_fail, h=h)


def _masked(k: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """Derivatives with dead rows zeroed (dead rows stay where they were frozen)."""
    if not np.all(alive):
        k = k.copy()
        k[~alive] = 0.0
    return k
