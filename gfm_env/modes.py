"""Limiter modes of REGFM_A1: which hold, and where inside a step they switch.

The anti-windup holds of the integrators (xv at Emin/Emax; xpmax, xpmin, xqmax, xqmin at 0)
and the PI-limiter branches (Pmax, Pmin, Qmax, Qmin acting) are piecewise: the solver
(:mod:`gfm_env.solver`) sets them from the state after each step (:func:`update_modes`),
holds them over the next step so the right-hand side is smooth inside it, shortens a step
to the first switch (:func:`switch_fraction`) and puts overshooting integrators back on
their bound (:func:`project`). The rules are those of the equations in
:mod:`gfm_env.devices`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from gfm_env.devices import (
    EMAX,
    EMIN,
    FASTMATH,
    G_QSET,
    G_VSET,
    HOLD_XPMAX,
    HOLD_XPMIN,
    HOLD_XQMAX,
    HOLD_XQMIN,
    HOLD_XV,
    KIV,
    KPPMAX,
    KPQMAX,
    MQ,
    N_MODES,
    ON_PMAX,
    ON_PMIN,
    ON_QMAX,
    ON_QMIN,
    PF,
    PLIM,
    PMAX,
    PMIN,
    QF,
    QLIM,
    QMAX,
    QMIN,
    VF,
    XPMAX,
    XPMIN,
    XQMAX,
    XQMIN,
    XV,
    gfm_index,
    gfm_state,
    gfm_vref,
    limited_droop,
    max_branch_arg,
    min_branch_arg,
)


@njit(cache=True)
def update_modes(x: np.ndarray, ns: int, gp: np.ndarray, sc: np.ndarray, modes: np.ndarray) -> bool:
    """Set every limiter mode from state ``x`` (anti-windup and PI-branch rules); True if any changed.

    The solver keeps these modes over a whole step, so the right-hand side is smooth inside
    a step and the error estimate stays valid; a switch inside a step is located by
    shortening the step (:func:`switch_fraction`). Integrators that crossed their bound are
    put back on it (:func:`project`; their clamped output is the same).
    """
    ng = gp.shape[1]
    changed = False
    p_on, q_on = sc[PLIM] > 0.0, sc[QLIM] > 0.0
    for j in range(ng):
        Pf = gfm_state(x, PF, j, ns, ng)
        Qf = gfm_state(x, QF, j, ns, ng)
        xv = gfm_state(x, XV, j, ns, ng)
        arg_qmax = max_branch_arg(sc[KPQMAX], sc[QMAX], Qf, gfm_state(x, XQMAX, j, ns, ng))
        arg_qmin = min_branch_arg(sc[KPQMAX], sc[QMIN], Qf, gfm_state(x, XQMIN, j, ns, ng))
        on_qmax = q_on and arg_qmax > 0.0
        on_qmin = q_on and arg_qmin > 0.0
        vref = limited_droop(gp[G_VSET, j] + sc[MQ] * (gp[G_QSET, j] - Qf), on_qmax, on_qmin, arg_qmax, arg_qmin)
        d_v = sc[KIV] * (vref - gfm_state(x, VF, j, ns, ng))
        # A limiter that is off keeps its integrators at zero: never held, never released.
        new = (
            (xv >= sc[EMAX] and d_v > 0.0) or (xv <= sc[EMIN] and d_v < 0.0),
            p_on and gfm_state(x, XPMAX, j, ns, ng) >= 0.0 and sc[PMAX] - Pf > 0.0,
            p_on and gfm_state(x, XPMIN, j, ns, ng) <= 0.0 and sc[PMIN] - Pf < 0.0,
            q_on and gfm_state(x, XQMAX, j, ns, ng) >= 0.0 and sc[QMAX] - Qf > 0.0,
            q_on and gfm_state(x, XQMIN, j, ns, ng) <= 0.0 and sc[QMIN] - Qf < 0.0,
            p_on and max_branch_arg(sc[KPPMAX], sc[PMAX], Pf, gfm_state(x, XPMAX, j, ns, ng)) > 0.0,
            p_on and min_branch_arg(sc[KPPMAX], sc[PMIN], Pf, gfm_state(x, XPMIN, j, ns, ng)) > 0.0,
            on_qmax,
            on_qmin,
        )
        for r in range(N_MODES):
            value = 1.0 if new[r] else 0.0
            if value != modes[r, j]:
                modes[r, j] = value
                changed = True
    return changed


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _hold_xv_arg(x: np.ndarray, j: int, ns: int, ng: int, gp: np.ndarray, sc: np.ndarray, modes: np.ndarray) -> float:
    """> 0 while the voltage integrator of GFM ``j`` keeps pushing against its bound."""
    d_v = sc[KIV] * (gfm_vref(x, j, ns, ng, gp, sc, modes) - gfm_state(x, VF, j, ns, ng))
    return d_v if gfm_state(x, XV, j, ns, ng) >= sc[EMAX] else -d_v


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _crossing(theta: float, on: bool, g0: float, g1: float) -> float:
    """``theta`` lowered to where the switching function g (> 0 while on) changes side."""
    if (g1 > 0.0) != on:
        th = g0 / (g0 - g1) if g0 != g1 else 0.0
        return min(theta, max(th, 0.0))
    return theta


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _pair_crossing(theta: float, hold_max: bool, hold_min: bool, on_max: bool, on_min: bool, kp: float, upper: float,
                   lower: float, v0: float, v1: float, imax0: float, imax1: float, imin0: float, imin1: float) -> float:
    """``theta`` lowered to the first switch of one limiter pair (P or Q) over the step: its
    held integrators' release and its two PI branches. Scalars only (see devices.max_branch_arg)."""
    if hold_max:
        theta = _crossing(theta, True, upper - v0, upper - v1)
    if hold_min:
        theta = _crossing(theta, True, v0 - lower, v1 - lower)
    theta = _crossing(theta, on_max, max_branch_arg(kp, upper, v0, imax0), max_branch_arg(kp, upper, v1, imax1))
    return _crossing(theta, on_min, min_branch_arg(kp, lower, v0, imin0), min_branch_arg(kp, lower, v1, imin1))


@njit(cache=True, fastmath=FASTMATH)
def switch_fraction(y0: np.ndarray, y1: np.ndarray, modes: np.ndarray, ns: int, gp: np.ndarray,
                    sc: np.ndarray) -> float:
    """Fraction of the step y0 -> y1 at which the first mode should have switched (2.0: none).

    Linear interpolation of each switching function between the step ends. Held
    integrators are checked for release only: reaching a bound needs no location, the
    projection is exact for their output.
    """
    ng = gp.shape[1]
    theta = 2.0
    p_on, q_on = sc[PLIM] > 0.0, sc[QLIM] > 0.0
    for j in range(ng):
        if modes[HOLD_XV, j] > 0.0:
            theta = _crossing(theta, True, _hold_xv_arg(y0, j, ns, ng, gp, sc, modes),
                              _hold_xv_arg(y1, j, ns, ng, gp, sc, modes))
        if p_on:
            theta = _pair_crossing(theta, modes[HOLD_XPMAX, j] > 0.0, modes[HOLD_XPMIN, j] > 0.0,
                                   modes[ON_PMAX, j] > 0.0, modes[ON_PMIN, j] > 0.0, sc[KPPMAX], sc[PMAX], sc[PMIN],
                                   gfm_state(y0, PF, j, ns, ng), gfm_state(y1, PF, j, ns, ng),
                                   gfm_state(y0, XPMAX, j, ns, ng), gfm_state(y1, XPMAX, j, ns, ng),
                                   gfm_state(y0, XPMIN, j, ns, ng), gfm_state(y1, XPMIN, j, ns, ng))
        if q_on:
            theta = _pair_crossing(theta, modes[HOLD_XQMAX, j] > 0.0, modes[HOLD_XQMIN, j] > 0.0,
                                   modes[ON_QMAX, j] > 0.0, modes[ON_QMIN, j] > 0.0, sc[KPQMAX], sc[QMAX], sc[QMIN],
                                   gfm_state(y0, QF, j, ns, ng), gfm_state(y1, QF, j, ns, ng),
                                   gfm_state(y0, XQMAX, j, ns, ng), gfm_state(y1, XQMAX, j, ns, ng),
                                   gfm_state(y0, XQMIN, j, ns, ng), gfm_state(y1, XQMIN, j, ns, ng))
    return theta


@njit(cache=True)
def project(y: np.ndarray, ns: int, ng: int, sc: np.ndarray) -> bool:
    """Put integrators that overshot their bound back on it; True if any moved."""
    moved = False
    for j in range(ng):
        k = gfm_index(XV, j, ns, ng)
        v = min(max(y[k], sc[EMIN]), sc[EMAX])
        for blk, sign in ((XPMAX, 1.0), (XQMAX, 1.0), (XPMIN, -1.0), (XQMIN, -1.0)):
            q = gfm_index(blk, j, ns, ng)
            if sign * y[q] > 0.0:
                y[q] = 0.0
                moved = True
        if v != y[k]:
            y[k] = v
            moved = True
    return moved
