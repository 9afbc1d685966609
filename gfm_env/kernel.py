"""Compiled engine: the same equations as :mod:`gfm_env.devices`, one row at a time.

:meth:`gfm_env.simulator.System.derivatives` (numpy, vectorised over units and rows) is
the readable reference; this module is the fast path. Each event (row) is integrated
on its own with an adaptive Dormand-Prince 5(4) and dense output, rows run in parallel
(numba ``prange``), so a batch row equals the single run exactly and a diverging row
never touches another. Tests hold the two engines to each other.

State layout per row (as in :class:`gfm_env.simulator.System`): SG ``delta`` (ns),
SG ``domega`` (ns), then the nine GFM blocks of :data:`gfm_env.devices.GFM_STATES`.

Threading layer: numba's default on Linux is GNU OpenMP, which kills a process forked
after it started its threads ("fork() called from a process already using GNU OpenMP").
Gymnasium's ``AsyncVectorEnv`` forks by default, so the package asks numba for a
*fork-safe* layer (TBB if a compatible one is installed, else numba's own workqueue,
about 7 % slower here) unless ``NUMBA_THREADING_LAYER`` is set. The workqueue layer is
not safe against two threads launching kernels at once; :func:`integrate_batch` holds
the GIL for its whole run (no ``nogil``), so Python threads take turns.
"""

from __future__ import annotations

import math
import os

import numba
import numpy as np
from numba import njit, prange

if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "forksafe"

from gfm_env.case68 import OMEGA_B
from gfm_env.integrate import _B, _E, _P

# Indices into the scalar parameter vector (see pack_params).
MQ, TPF, TQF, TVF, KPV, KIV, EMAX, EMIN, PMAX, PMIN = range(10)
KPPMAX, KIPMAX, QMAX, QMIN, KPQMAX, KIQMAX, PLIM, QLIM, ILIM, OMEGA_LIM, ANGLE_LIM = range(10, 21)
# Rows of the per-unit arrays.
SG_M, SG_D, SG_E, SG_PM = range(4)
G_S, G_PSET, G_QSET, G_VSET, G_ZR, G_ZX, G_IMAX = range(7)

_A = np.zeros((6, 6))
_A[1, :1] = [1 / 5]
_A[2, :2] = [3 / 40, 9 / 40]
_A[3, :3] = [44 / 45, -56 / 15, 32 / 9]
_A[4, :4] = [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]
_A[5, :5] = [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]

_FAST = {"reassoc", "contract", "nsz", "arcp"}  # no 'nnan'/'ninf': divergence is detected
#: Steps are shortened to land within this of an integrator's release from its bound [s].
H_EVENT = 1e-4
#: Step attempts per event before the row is stopped as hung.
MAX_TRIES = 2_000_000


def pack_params(system: object, omega_limit: float, angle_limit: float) -> tuple[np.ndarray, ...]:
    """Device parameters as the flat arrays the kernel reads: (sg, gfm, scalars)."""
    sg, g = system.sg, system.gfm
    p = g.p
    sgp = np.ascontiguousarray(np.stack([sg.M, sg.D, sg.E, sg.Pm]))
    Z = g.Z
    gp = np.ascontiguousarray(np.stack([g.S, g.Pset, g.Qset, g.Vset, Z.real, Z.imag, g.Imax_sys]))
    sc = np.array([p.mq, p.TPf, p.TQf, p.TVf, p.kpv, p.kiv, p.Emax, p.Emin, p.Pmax, p.Pmin,
                   p.kppmax, p.kipmax, p.Qmax, p.Qmin, p.kpqmax, p.kiqmax,
                   float(p.p_limiter), float(p.q_limiter), float(p.current_limiter),
                   omega_limit, angle_limit])
    return sgp, gp, sc


@njit(cache=True, fastmath=_FAST, inline="always")
def _matvec(Yr: np.ndarray, Yi: np.ndarray, Er: np.ndarray, Ei: np.ndarray,
            Ir: np.ndarray, Ii: np.ndarray) -> None:
    n = Er.shape[0]
    for a in range(n):
        sr = 0.0
        si = 0.0
        for b in range(n):
            sr += Yr[a, b] * Er[b] - Yi[a, b] * Ei[b]
            si += Yr[a, b] * Ei[b] + Yi[a, b] * Er[b]
        Ir[a] = sr
        Ii[a] = si


@njit(cache=True, fastmath=_FAST, inline="always")
def _limiter_arg(x: np.ndarray, r: int, j: int, ns: int, ng: int, sc: np.ndarray) -> float:
    """Signed argument of PI-limiter branch r (5 Pmax, 6 Pmin, 7 Qmax, 8 Qmin): > 0 when
    the branch acts (its min(., 0) / max(., 0) passes the value through)."""
    base = 2 * ns
    Pf = x[base + ng + j]
    Qf = x[base + 2 * ng + j]
    xi = x[base + r * ng + j]
    if r == 5:
        return -(sc[KPPMAX] * (sc[PMAX] - Pf) + min(xi, 0.0))
    if r == 6:
        return sc[KPPMAX] * (sc[PMIN] - Pf) + max(xi, 0.0)
    if r == 7:
        return -(sc[KPQMAX] * (sc[QMAX] - Qf) + min(xi, 0.0))
    return sc[KPQMAX] * (sc[QMIN] - Qf) + max(xi, 0.0)


@njit(cache=True, fastmath=_FAST, inline="always")
def _vref(x: np.ndarray, j: int, ns: int, ng: int, gp: np.ndarray, sc: np.ndarray, frozen: np.ndarray
          ) -> float:
    base = 2 * ns
    Qf = x[base + 2 * ng + j]
    v = gp[G_VSET, j] + sc[MQ] * (gp[G_QSET, j] - Qf)
    if frozen[7, j]:
        v -= _limiter_arg(x, 7, j, ns, ng, sc)
    if frozen[8, j]:
        v += _limiter_arg(x, 8, j, ns, ng, sc)
    return v


@njit(cache=True, fastmath=_FAST, inline="always")
def _droop(x: np.ndarray, j: int, ns: int, ng: int, mp: np.ndarray, gp: np.ndarray, sc: np.ndarray,
           frozen: np.ndarray) -> float:
    base = 2 * ns
    Pf = x[base + ng + j]
    dw = mp[j] * (gp[G_PSET, j] - Pf)
    if frozen[5, j]:
        dw -= _limiter_arg(x, 5, j, ns, ng, sc)
    if frozen[6, j]:
        dw += _limiter_arg(x, 6, j, ns, ng, sc)
    return dw


@njit(cache=True)
def _current_limit(Yc: np.ndarray, E: np.ndarray, I: np.ndarray, ns: int, ng: int,
                   gp: np.ndarray, limited: np.ndarray) -> None:
    """Same rule as System._current_limit: limited units become current sources."""
    n = ns + ng
    I_lim = np.zeros(ng, dtype=np.complex128)
    for j in range(ng):
        a = abs(I[ns + j])
        if a > gp[G_IMAX, j]:
            limited[j] = True
            I_lim[j] = I[ns + j] / a * gp[G_IMAX, j]
    for _ in range(ng):
        M = np.zeros((ng, ng), dtype=np.complex128)
        rhs = np.zeros(ng, dtype=np.complex128)
        for j in range(ng):
            if limited[j]:
                acc = I_lim[j]
                for s in range(ns):
                    acc -= Yc[ns + j, s] * E[s]
                rhs[j] = acc
                for k in range(ng):
                    M[j, k] = Yc[ns + j, ns + k]
            else:
                M[j, j] = 1.0
                rhs[j] = E[ns + j]
        Eg = np.linalg.solve(M, rhs)
        for j in range(ng):
            E[ns + j] = Eg[j]
        for a in range(n):
            acc = 0j
            for b in range(n):
                acc += Yc[a, b] * E[b]
            I[a] = acc
        new = False
        for j in range(ng):
            if not limited[j]:
                a = abs(I[ns + j])
                if a > gp[G_IMAX, j] * (1 + 1e-9):
                    limited[j] = True
                    I_lim[j] = I[ns + j] / a * gp[G_IMAX, j]
                    new = True
        if not new:
            break


@njit(cache=True, fastmath=_FAST)
def rhs(x: np.ndarray, Yr: np.ndarray, Yi: np.ndarray, Yc: np.ndarray, mp: np.ndarray,
        sgp: np.ndarray, gp: np.ndarray, sc: np.ndarray, frozen: np.ndarray, dx: np.ndarray,
        net: np.ndarray, work: np.ndarray) -> None:
    """dx/dt of one row.

    ``frozen`` (9, ng) holds the limiter modes, fixed over a step (see :func:`modes`).
    ``net`` (4, ng) receives P, Q [inverter base], |Vt| [pu] and the current-limit flag;
    ``work`` is scratch of shape (5, ns + ng).
    """
    ns = sgp.shape[1]
    ng = gp.shape[1]
    n = ns + ng
    base = 2 * ns
    Er, Ei, Ir, Ii, vref = work[0], work[1], work[2], work[3], work[4]
    for i in range(ns):
        Er[i] = sgp[SG_E, i] * math.cos(x[i])
        Ei[i] = sgp[SG_E, i] * math.sin(x[i])
    for j in range(ng):
        vref[j] = _vref(x, j, ns, ng, gp, sc, frozen)
        emag = sc[KPV] * (vref[j] - x[base + 3 * ng + j])
        emag += min(max(x[base + 4 * ng + j], sc[EMIN]), sc[EMAX])
        emag = min(max(emag, sc[EMIN]), sc[EMAX])
        Er[ns + j] = emag * math.cos(x[base + j])
        Ei[ns + j] = emag * math.sin(x[base + j])
    _matvec(Yr, Yi, Er, Ei, Ir, Ii)
    over = False
    if sc[ILIM] > 0.0:
        for j in range(ng):
            if Ir[ns + j] ** 2 + Ii[ns + j] ** 2 > gp[G_IMAX, j] ** 2:
                over = True
    # Allocated only when a unit is over its limit (rare): the hot path stays allocation-free.
    limited = np.zeros(ng if over else 0, dtype=np.bool_)
    if over:
        E = Er + 1j * Ei
        I = Ir + 1j * Ii
        _current_limit(Yc, E, I, ns, ng, gp, limited)
        for a in range(n):
            Er[a], Ei[a], Ir[a], Ii[a] = E[a].real, E[a].imag, I[a].real, I[a].imag
    for i in range(ns):
        Pe = Er[i] * Ir[i] + Ei[i] * Ii[i]
        dw = x[ns + i]
        dx[i] = OMEGA_B * dw
        dx[ns + i] = (sgp[SG_PM, i] - Pe - sgp[SG_D, i] * dw) / sgp[SG_M, i]
    for j in range(ng):
        k = ns + j
        zr, zx = gp[G_ZR, j], gp[G_ZX, j]
        vr = Er[k] - (zr * Ir[k] - zx * Ii[k])
        vi = Ei[k] - (zr * Ii[k] + zx * Ir[k])
        P = (vr * Ir[k] + vi * Ii[k]) / gp[G_S, j]
        Q = (vi * Ir[k] - vr * Ii[k]) / gp[G_S, j]
        Vt = math.sqrt(vr * vr + vi * vi)
        net[0, j], net[1, j], net[2, j], net[3, j] = P, Q, Vt, 1.0 if over and limited[j] else 0.0
        Pf = x[base + ng + j]
        Qf = x[base + 2 * ng + j]
        Vf = x[base + 3 * ng + j]
        dx[base + j] = OMEGA_B * _droop(x, j, ns, ng, mp, gp, sc, frozen)
        dx[base + ng + j] = (P - Pf) / sc[TPF]
        dx[base + 2 * ng + j] = (Q - Qf) / sc[TQF]
        dx[base + 3 * ng + j] = (Vt - Vf) / sc[TVF]
        dx[base + 4 * ng + j] = 0.0 if frozen[0, j] else sc[KIV] * (vref[j] - Vf)
        p_on, q_on = sc[PLIM] > 0.0, sc[QLIM] > 0.0
        dx[base + 5 * ng + j] = 0.0 if frozen[1, j] or not p_on else sc[KIPMAX] * (sc[PMAX] - Pf)
        dx[base + 6 * ng + j] = 0.0 if frozen[2, j] or not p_on else sc[KIPMAX] * (sc[PMIN] - Pf)
        dx[base + 7 * ng + j] = 0.0 if frozen[3, j] or not q_on else sc[KIQMAX] * (sc[QMAX] - Qf)
        dx[base + 8 * ng + j] = 0.0 if frozen[4, j] or not q_on else sc[KIQMAX] * (sc[QMIN] - Qf)


@njit(cache=True)
def modes(x: np.ndarray, ns: int, gp: np.ndarray, sc: np.ndarray, frozen: np.ndarray) -> bool:
    """Switching modes of every limiter at state ``x`` (the rules of ``devices.REGFMA1``).

    Rows 0-4: the integrators xv, xpmax, xpmin, xqmax, xqmin are held (their bound
    reached and their input pushing outwards). Rows 5-8: the Pmax, Pmin, Qmax, Qmin PI
    branches act (the min/max passes their value). The kernel keeps these modes over a
    whole step, so the right-hand side is smooth inside a step and the error estimate
    stays valid; a switch inside a step is located by shortening the step
    (:func:`_switch_fraction`). Integrators that crossed their bound are projected
    back onto it (:func:`_project`; their clamped output is the same). Returns True if
    any mode changed.
    """
    ng = gp.shape[1]
    base = 2 * ns
    changed = False
    p_on, q_on = sc[PLIM] > 0.0, sc[QLIM] > 0.0
    new = np.empty(9)
    for j in range(ng):
        Pf = x[base + ng + j]
        Qf = x[base + 2 * ng + j]
        xv = x[base + 4 * ng + j]
        new[7] = 1.0 if q_on and _limiter_arg(x, 7, j, ns, ng, sc) > 0.0 else 0.0
        new[8] = 1.0 if q_on and _limiter_arg(x, 8, j, ns, ng, sc) > 0.0 else 0.0
        vref = gp[G_VSET, j] + sc[MQ] * (gp[G_QSET, j] - Qf)
        if new[7]:
            vref -= _limiter_arg(x, 7, j, ns, ng, sc)
        if new[8]:
            vref += _limiter_arg(x, 8, j, ns, ng, sc)
        d_v = sc[KIV] * (vref - x[base + 3 * ng + j])
        new[0] = 1.0 if (xv >= sc[EMAX] and d_v > 0.0) or (xv <= sc[EMIN] and d_v < 0.0) else 0.0
        # A limiter that is off keeps its integrators at zero: never held, never released.
        new[1] = 1.0 if p_on and x[base + 5 * ng + j] >= 0.0 and sc[PMAX] - Pf > 0.0 else 0.0
        new[2] = 1.0 if p_on and x[base + 6 * ng + j] <= 0.0 and sc[PMIN] - Pf < 0.0 else 0.0
        new[3] = 1.0 if q_on and x[base + 7 * ng + j] >= 0.0 and sc[QMAX] - Qf > 0.0 else 0.0
        new[4] = 1.0 if q_on and x[base + 8 * ng + j] <= 0.0 and sc[QMIN] - Qf < 0.0 else 0.0
        new[5] = 1.0 if p_on and _limiter_arg(x, 5, j, ns, ng, sc) > 0.0 else 0.0
        new[6] = 1.0 if p_on and _limiter_arg(x, 6, j, ns, ng, sc) > 0.0 else 0.0
        for r in range(9):
            if new[r] != frozen[r, j]:
                frozen[r, j] = new[r]
                changed = True
    return changed


@njit(cache=True, inline="always")
def _switch_arg(x: np.ndarray, r: int, j: int, ns: int, ng: int, gp: np.ndarray, sc: np.ndarray,
                frozen: np.ndarray) -> float:
    """Signed switching function of mode r of unit j: > 0 while the mode is on."""
    base = 2 * ns
    if r == 0:
        d_v = sc[KIV] * (_vref(x, j, ns, ng, gp, sc, frozen) - x[base + 3 * ng + j])
        return d_v if x[base + 4 * ng + j] >= sc[EMAX] else -d_v
    if r == 1:
        return sc[PMAX] - x[base + ng + j]
    if r == 2:
        return x[base + ng + j] - sc[PMIN]
    if r == 3:
        return sc[QMAX] - x[base + 2 * ng + j]
    if r == 4:
        return x[base + 2 * ng + j] - sc[QMIN]
    return _limiter_arg(x, r, j, ns, ng, sc)


@njit(cache=True)
def _switch_fraction(y0: np.ndarray, y1: np.ndarray, frozen: np.ndarray, ns: int, gp: np.ndarray,
                     sc: np.ndarray) -> float:
    """Fraction of the step at which the first mode should have switched (2.0: none).

    Linear interpolation of the switching function between the step ends. Held
    integrators (rows 0-4) are checked for release only: reaching a bound needs no
    location, the projection is exact for their output.
    """
    ng = gp.shape[1]
    theta = 2.0
    p_on, q_on = sc[PLIM] > 0.0, sc[QLIM] > 0.0
    for r in range(9):
        if (r in (1, 2, 5, 6) and not p_on) or (r in (3, 4, 7, 8) and not q_on):
            continue
        for j in range(ng):
            on = frozen[r, j] > 0.0
            if r < 5 and not on:
                continue
            g1 = _switch_arg(y1, r, j, ns, ng, gp, sc, frozen)
            if (g1 > 0.0) != on:
                g0 = _switch_arg(y0, r, j, ns, ng, gp, sc, frozen)
                th = g0 / (g0 - g1) if g0 != g1 else 0.0
                theta = min(theta, max(th, 0.0))
    return theta


@njit(cache=True)
def _dense(y: np.ndarray, K: np.ndarray, h: float, theta: float, out: np.ndarray) -> None:
    """State at t + θh from the step's 4th-order interpolant."""
    for q in range(y.shape[0]):
        acc = 0.0
        for j in range(7):
            acc += K[j, q] * theta * (_P[j, 0] + theta * (_P[j, 1] + theta * (_P[j, 2] + theta * _P[j, 3])))
        out[q] = y[q] + h * acc


@njit(cache=True)
def _project(y: np.ndarray, ns: int, ng: int, sc: np.ndarray) -> bool:
    """Put integrators that overshot their bound back on it; True if any moved."""
    base = 2 * ns
    moved = False
    for j in range(ng):
        k = base + 4 * ng + j
        v = min(max(y[k], sc[EMIN]), sc[EMAX])
        for blk, sign in ((5, 1.0), (7, 1.0), (6, -1.0), (8, -1.0)):
            q = base + blk * ng + j
            if sign * y[q] > 0.0:
                y[q] = 0.0
                moved = True
        if v != y[k]:
            y[k] = v
            moved = True
    return moved


@njit(cache=True)
def _diverged(y: np.ndarray, ns: int, ng: int, sgp: np.ndarray, sc: np.ndarray) -> bool:
    msum = 0.0
    dcoi = 0.0
    for i in range(ns):
        if not (math.isfinite(y[i]) and math.isfinite(y[ns + i])):
            return True
        if abs(y[ns + i]) > sc[OMEGA_LIM]:
            return True
        dcoi += sgp[SG_M, i] * y[i]
        msum += sgp[SG_M, i]
    dcoi /= msum
    for i in range(ns):
        if abs(y[i] - dcoi) > sc[ANGLE_LIM]:
            return True
    for j in range(ng):
        if abs(y[2 * ns + j] - dcoi) > sc[ANGLE_LIM]:
            return True
    for k in range(2 * ns, y.shape[0]):
        if not math.isfinite(y[k]):
            return True
    return False


@njit(cache=True)
def _record(k: int, y: np.ndarray, Yr: np.ndarray, Yi: np.ndarray, Yc: np.ndarray, mp: np.ndarray,
            sgp: np.ndarray, gp: np.ndarray, sc: np.ndarray, full: bool, o_sg: np.ndarray,
            o_g: np.ndarray, o_net: np.ndarray, frozen: np.ndarray, scratch: np.ndarray, net: np.ndarray,
            work: np.ndarray) -> None:
    ns = sgp.shape[1]
    ng = gp.shape[1]
    for i in range(ns):
        o_sg[k, i] = y[ns + i]
    for j in range(ng):
        o_g[k, j] = _droop(y, j, ns, ng, mp, gp, sc, frozen)
    if full:
        rhs(y, Yr, Yi, Yc, mp, sgp, gp, sc, frozen, scratch, net, work)
        for r in range(4):
            for j in range(ng):
                o_net[r, k, j] = net[r, j]


@njit(cache=True)
def integrate_row(x0: np.ndarray, Ys: np.ndarray, seg_idx: np.ndarray, seg_end: np.ndarray,
                  n_seg: int, mp: np.ndarray, sgp: np.ndarray, gp: np.ndarray, sc: np.ndarray, t_out: np.ndarray,
                  rtol: float, atol: float, fixed_step: float, full: bool, o_sg: np.ndarray,
                  o_g: np.ndarray, o_net: np.ndarray, counters: np.ndarray) -> float:
    """Integrate one event over its segments; returns the failure time (inf if stable).

    Args:
        Ys: Unique reduced matrices (n_unique, n, n); ``seg_idx[s]`` picks segment s's.
        seg_end: End time of each segment [s].
        n_seg: Number of segments used (the arrays may be padded).
        fixed_step: > 0 for fixed steps, else adaptive.
        counters: (steps, rejected, fev) accumulated.
    """
    ns = sgp.shape[1]
    ng = gp.shape[1]
    n = x0.shape[0]
    n_t = t_out.shape[0]
    y = x0.copy()
    K = np.empty((7, n))
    ytmp = np.empty(n)
    ynew = np.empty(n)
    scratch = np.empty(n)
    net = np.empty((4, ng))
    work = np.empty((5, ns + ng))
    frozen = np.zeros((9, ng))
    modes(y, ns, gp, sc, frozen)
    tries = 0
    t = 0.0
    h = fixed_step if fixed_step > 0 else 1e-3
    h_min = 1e-7
    k_out = 0
    t_fail = np.inf
    for s in range(n_seg):
        Yc = Ys[seg_idx[s]]
        Yr = np.ascontiguousarray(Yc.real)
        Yi = np.ascontiguousarray(Yc.imag)
        t_end = seg_end[s]
        # A sample at a breakpoint shows the network after the change (right-continuous).
        if k_out == 0 and t_out[0] == t:
            k_out = 1
        if k_out > 0 and abs(t_out[k_out - 1] - t) <= 1e-12 * max(1.0, t):
            _record(k_out - 1, y, Yr, Yi, Yc, mp, sgp, gp, sc, full, o_sg, o_g, o_net, frozen, scratch, net, work)
        rhs(y, Yr, Yi, Yc, mp, sgp, gp, sc, frozen, K[0], net, work)
        counters[2] += 1
        while t < t_end - 1e-12 * max(1.0, t_end):
            tries += 1
            if tries > MAX_TRIES:  # a hang guard; never reached in the tested configurations
                h = -1.0
                break
            h = min(h, t_end - t)
            for st in range(1, 6):
                for q in range(n):
                    acc = 0.0
                    for j in range(st):
                        acc += _A[st, j] * K[j, q]
                    ytmp[q] = y[q] + h * acc
                rhs(ytmp, Yr, Yi, Yc, mp, sgp, gp, sc, frozen, K[st], net, work)
            for q in range(n):
                acc = 0.0
                for j in range(6):
                    acc += _B[j] * K[j, q]
                ynew[q] = y[q] + h * acc
            rhs(ynew, Yr, Yi, Yc, mp, sgp, gp, sc, frozen, K[6], net, work)
            counters[2] += 6
            err = 0.0
            if fixed_step <= 0:
                for q in range(n):
                    e = 0.0
                    for j in range(7):
                        e += _E[j] * K[j, q]
                    sc_q = atol + rtol * max(abs(y[q]), abs(ynew[q]))
                    err += (h * e / sc_q) ** 2
                err = math.sqrt(err / n)
                if not math.isfinite(err):
                    err = 1e10
                if err > 1.0 and h > h_min:
                    counters[1] += 1
                    h = max(h_min, h * max(0.2, 0.9 * err ** -0.2))
                    continue
            if h > H_EVENT:
                # A limiter switches inside the step: redo the step up to just past the
                # switch (linear estimate of the switching time).
                theta = _switch_fraction(y, ynew, frozen, ns, gp, sc)
                h_switch = max(H_EVENT, theta * h + 0.5 * H_EVENT)
                if h_switch < h:
                    h = h_switch
                    continue
            # A step forced through at h_min (a switching instant) is kept; divergence is
            # judged by the state alone.
            bad = _diverged(ynew, ns, ng, sgp, sc)
            if bad:
                _fill_nan(k_out, o_sg, o_g, o_net, full)
                return t + h
            while k_out < n_t and t_out[k_out] <= t + h + 1e-12:
                _dense(y, K, h, (t_out[k_out] - t) / h, ytmp)
                _record(k_out, ytmp, Yr, Yi, Yc, mp, sgp, gp, sc, full, o_sg, o_g, o_net, frozen, scratch, net, work)
                k_out += 1
            t += h
            for q in range(n):
                y[q] = ynew[q]
                K[0, q] = K[6, q]
            counters[0] += 1
            if _project(y, ns, ng, sc) | modes(y, ns, gp, sc, frozen):
                rhs(y, Yr, Yi, Yc, mp, sgp, gp, sc, frozen, K[0], net, work)
                counters[2] += 1
            if fixed_step > 0:
                h = fixed_step
            else:
                h = h * (10.0 if err == 0.0 else min(10.0, 0.9 * err ** -0.2))
        if h < 0.0:
            t_fail = t
            _fill_nan(k_out, o_sg, o_g, o_net, full)
            return t_fail
        t = t_end
    return t_fail


@njit(cache=True)
def _fill_nan(k_out: int, o_sg: np.ndarray, o_g: np.ndarray, o_net: np.ndarray, full: bool) -> None:
    """Samples from ``k_out`` on are undefined after a row stops."""
    o_sg[k_out:] = np.nan
    o_g[k_out:] = np.nan
    if full:
        o_net[:, k_out:] = np.nan


@njit(cache=True, parallel=True)
def integrate_batch(x0: np.ndarray, Ys: np.ndarray, seg_idx: np.ndarray, seg_end: np.ndarray,
                    n_seg: np.ndarray, mp: np.ndarray, sgp: np.ndarray, gp: np.ndarray, sc: np.ndarray,
                    t_out: np.ndarray, rtol: float, atol: float, fixed_step: float, full: bool, o_sg: np.ndarray,
                    o_g: np.ndarray, o_net: np.ndarray, counters: np.ndarray, t_fail: np.ndarray) -> None:
    """Integrate B rows in parallel; outputs (B, n_t, ...) and t_fail (B,).

    Rows are dealt to the threads alternately (prange splits its range into contiguous
    blocks), so a batch sorted by cost, such as a gain sweep, still loads every core.
    """
    B = x0.shape[0]
    order = np.concatenate((np.arange(0, B, 2), np.arange(1, B, 2)))
    for k in prange(B):
        b = order[k]
        t_fail[b] = integrate_row(x0[b], Ys, seg_idx[b], seg_end[b], n_seg[b], mp[b], sgp, gp, sc, t_out, rtol,
                                  atol, fixed_step, full, o_sg[b], o_g[b], o_net[b], counters[b])
