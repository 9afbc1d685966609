"""The network interface: source voltages in, currents and terminal quantities out.

With sources behind impedances and constant-admittance loads the network is linear and
reduced to the internal source nodes (:mod:`gfm_env.network`), so the injected currents
are ``I = Y_red E``. A GFM whose current exceeds Imax becomes a current source that
injects Imax at the angle of its unlimited current (:func:`limit_current`). :func:`rhs`
assembles one row's dx/dt from the device equations of :mod:`gfm_env.devices` and this
interface; it is the only right-hand side there is: the solver, the small-signal analysis
and the reference integrations in the tests all evaluate it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from gfm_env.devices import (
    FASTMATH,
    G_IMAX,
    G_S,
    G_ZR,
    G_ZX,
    ILIM,
    N_MODES,
    gfm_derivatives,
    gfm_emfs,
    gfm_omega,
    sg_derivatives,
    sg_emfs,
)
from gfm_env.modes import update_modes

#: Rows of the ``net`` output of :func:`rhs`: P, Q [inverter base], |Vt| [pu], in current
#: limit (1/0), and the voltage controller's |E| [pu] (before any current limiting).
NET_P, NET_Q, NET_V, NET_LIMITED, NET_E = range(5)
N_NET = 5


@njit(cache=True, fastmath=FASTMATH, inline="always")
def matvec(Yr: np.ndarray, Yi: np.ndarray, Er: np.ndarray, Ei: np.ndarray, Ir: np.ndarray, Ii: np.ndarray) -> None:
    """I = Y E with real and imaginary parts apart (vectorises well)."""
    n = Er.shape[0]
    for a in range(n):
        sr = 0.0
        si = 0.0
        for b in range(n):
            sr += Yr[a, b] * Er[b] - Yi[a, b] * Ei[b]
            si += Yr[a, b] * Ei[b] + Yi[a, b] * Er[b]
        Ir[a] = sr
        Ii[a] = si


@njit(cache=True)
def _solve_with_sources(Yc: np.ndarray, E: np.ndarray, I: np.ndarray, ns: int, ng: int, limited: np.ndarray,
                        I_lim: np.ndarray) -> None:
    """Network solution with the GFMs in ``limited`` as current sources ``I_lim``.

    Each limited unit is represented by the virtual EMF that drives exactly its current,
    so the other units' currents and all voltages follow from the same reduced matrix;
    ``E`` and ``I`` are updated in place. The virtual EMFs solve the k x k system of the
    k limited units' rows (Gaussian elimination with partial pivoting, written out so the
    result does not depend on a LAPACK build or on how it was compiled).
    """
    n = ns + ng
    units = np.nonzero(limited)[0]
    k = units.shape[0]
    M = np.empty((k, k), dtype=np.complex128)
    b = np.empty(k, dtype=np.complex128)
    for r in range(k):
        row = ns + units[r]
        acc = I_lim[units[r]]
        for m in range(n):  # the known EMFs: SGs and unlimited GFMs
            if m < ns or not limited[m - ns]:
                acc -= Yc[row, m] * E[m]
        b[r] = acc
        for c in range(k):
            M[r, c] = Yc[row, ns + units[c]]
    for c in range(k):  # forward elimination, largest pivot first
        p = c
        for r in range(c + 1, k):
            if abs(M[r, c]) > abs(M[p, c]):
                p = r
        if p != c:
            for q in range(k):
                M[c, q], M[p, q] = M[p, q], M[c, q]
            b[c], b[p] = b[p], b[c]
        for r in range(c + 1, k):
            f = M[r, c] / M[c, c]
            for q in range(c, k):
                M[r, q] -= f * M[c, q]
            b[r] -= f * b[c]
    for c in range(k - 1, -1, -1):  # back substitution
        acc = b[c]
        for q in range(c + 1, k):
            acc -= M[c, q] * b[q]
        b[c] = acc / M[c, c]
    for r in range(k):
        E[ns + units[r]] = b[r]
    for a in range(n):
        acc = 0j
        for m in range(n):
            acc += Yc[a, m] * E[m]
        I[a] = acc


@njit(cache=True)
def limit_current(Yc: np.ndarray, E: np.ndarray, I: np.ndarray, ns: int, ng: int, gp: np.ndarray,
                  limited: np.ndarray) -> None:
    """The GFMs in ``limited`` inject Imax at the angle of their unlimited current; ``E``
    and ``I`` (the plain ``Y E`` solution on entry) are updated in place.

    The angle is the one the unit's own voltage-source solution commands, as a REGFM_A1
    current limit scales the unit's current command. For a held set this is smooth in
    the state, so the solver can integrate across a step with the set fixed.
    """
    I_lim = np.zeros(ng, dtype=np.complex128)
    for j in range(ng):
        if limited[j]:
            a = abs(I[ns + j])
            I_lim[j] = I[ns + j] / a * gp[G_IMAX, j] if a > 0.0 else gp[G_IMAX, j]
    _solve_with_sources(Yc, E, I, ns, ng, limited, I_lim)


@njit(cache=True)
def limit_set(Yc: np.ndarray, E: np.ndarray, I: np.ndarray, ns: int, ng: int, gp: np.ndarray,
              limited: np.ndarray) -> None:
    """The current-limit set at this state: every GFM whose unlimited current exceeds
    Imax, then every unit the re-solve pushes over (a few passes at most). ``E`` and ``I``
    (the unlimited solution) are left unchanged."""
    for j in range(ng):
        limited[j] = abs(I[ns + j]) > gp[G_IMAX, j]
    if not limited.any():
        return
    for _ in range(ng):
        Et, It = E.copy(), I.copy()
        limit_current(Yc, Et, It, ns, ng, gp, limited)
        new = False
        for j in range(ng):
            if not limited[j] and abs(It[ns + j]) > gp[G_IMAX, j] * (1 + 1e-9):
                limited[j] = True
                new = True
        if not new:
            return


@njit(cache=True)
def _limit_in_place(Yc: np.ndarray, Er: np.ndarray, Ei: np.ndarray, Ir: np.ndarray, Ii: np.ndarray, ns: int, ng: int,
                    gp: np.ndarray, limited: np.ndarray) -> None:
    """:func:`limit_current` on the real and imaginary parts of :func:`rhs`'s source voltages
    and currents."""
    E = Er + 1j * Ei
    I = Ir + 1j * Ii
    limit_current(Yc, E, I, ns, ng, gp, limited)
    for a in range(ns + ng):
        Er[a], Ei[a], Ir[a], Ii[a] = E[a].real, E[a].imag, I[a].real, I[a].imag


@njit(cache=True, fastmath=FASTMATH)
def rhs(x: np.ndarray, Yr: np.ndarray, Yi: np.ndarray, Yc: np.ndarray, mp: np.ndarray, sgp: np.ndarray,
        gp: np.ndarray, sc: np.ndarray, modes: np.ndarray, limited: np.ndarray, dx: np.ndarray, net: np.ndarray,
        work: np.ndarray) -> None:
    """dx/dt of one row for the limiter ``modes`` and current-limit set ``limited`` given
    (the solver holds both over a step: :func:`gfm_env.modes.update_modes`, :func:`update_limit_set`).

    Args:
        x: Row state (n_states,).
        Yr, Yi, Yc: Reduced admittance: real part, imaginary part, complex (n_src, n_src).
        mp: Droop gain of each GFM (ng,).
        sgp, gp, sc: Packed device parameters (``ClassicalGenerator.pack``, ``REGFMA1.pack``).
        modes: Limiter modes (N_MODES, ng), held fixed by the caller.
        limited: Current-limit set (ng,) (True: the unit injects Imax), held fixed by the caller.
        dx: Output (n_states,).
        net: Output (N_NET, ng): rows NET_P, NET_Q, NET_V, NET_LIMITED, NET_E.
        work: Scratch (5, ns + ng).
    """
    ns = sgp.shape[1]
    ng = gp.shape[1]
    Er, Ei, Ir, Ii, vref = work[0], work[1], work[2], work[3], work[4]
    sg_emfs(x, sgp, Er, Ei)
    gfm_emfs(x, ns, gp, sc, modes, vref, Er, Ei, net[NET_E])
    matvec(Yr, Yi, Er, Ei, Ir, Ii)
    over = sc[ILIM] > 0.0 and limited.any()
    if over:  # complex copies only when a unit is limited (rare): the hot path stays allocation-free
        _limit_in_place(Yc, Er, Ei, Ir, Ii, ns, ng, gp, limited)
    sg_derivatives(x, sgp, Er, Ei, Ir, Ii, dx)
    for j in range(ng):
        k = ns + j
        zr, zx = gp[G_ZR, j], gp[G_ZX, j]
        vr = Er[k] - (zr * Ir[k] - zx * Ii[k])
        vi = Ei[k] - (zr * Ii[k] + zx * Ir[k])
        net[NET_P, j] = (vr * Ir[k] + vi * Ii[k]) / gp[G_S, j]
        net[NET_Q, j] = (vi * Ir[k] - vr * Ii[k]) / gp[G_S, j]
        net[NET_V, j] = math.sqrt(vr * vr + vi * vi)
        net[NET_LIMITED, j] = 1.0 if over and limited[j] else 0.0
    gfm_derivatives(x, ns, mp, gp, sc, modes, net[NET_P], net[NET_Q], net[NET_V], vref, dx)


@njit(cache=True)
def over_limit_after_rhs(work: np.ndarray, ns: int, gp: np.ndarray) -> bool:
    """True if a GFM current of the last :func:`rhs` call (its scratch ``work``) exceeds Imax.

    Called after an :func:`rhs` with an empty current-limit set, whose currents are then the
    unlimited ones: False means the set at that state is empty, what :func:`update_limit_set`
    would find without solving the network again (the solver's test at each step's end).
    """
    Ir, Ii = work[2], work[3]
    for j in range(gp.shape[1]):
        if Ir[ns + j] ** 2 + Ii[ns + j] ** 2 > gp[G_IMAX, j] ** 2:
            return True
    return False


@njit(cache=True)
def update_limit_set(x: np.ndarray, Yr: np.ndarray, Yi: np.ndarray, Yc: np.ndarray, sgp: np.ndarray, gp: np.ndarray,
                     sc: np.ndarray, modes: np.ndarray, limited: np.ndarray, work: np.ndarray) -> bool:
    """Set ``limited`` to the current-limit set at state ``x`` (:func:`limit_set`); True if it changed."""
    ns = sgp.shape[1]
    ng = gp.shape[1]
    if sc[ILIM] <= 0.0:
        return False
    Er, Ei, Ir, Ii, vref = work[0], work[1], work[2], work[3], work[4]
    emag = np.empty(ng)
    sg_emfs(x, sgp, Er, Ei)
    gfm_emfs(x, ns, gp, sc, modes, vref, Er, Ei, emag)
    matvec(Yr, Yi, Er, Ei, Ir, Ii)
    new = np.zeros(ng, dtype=np.bool_)
    over = False
    for j in range(ng):
        if Ir[ns + j] ** 2 + Ii[ns + j] ** 2 > gp[G_IMAX, j] ** 2:
            over = True
    if over:
        limit_set(Yc, Er + 1j * Ei, Ir + 1j * Ii, ns, ng, gp, new)
    changed = False
    for j in range(ng):
        if new[j] != limited[j]:
            limited[j] = new[j]
            changed = True
    return changed


@njit(cache=True)
def rhs_rows(X: np.ndarray, Y: np.ndarray, mp: np.ndarray, sgp: np.ndarray, gp: np.ndarray, sc: np.ndarray,
             dX: np.ndarray, net: np.ndarray) -> None:
    """dx/dt of a batch of states (B, n_states), each with the limiter modes and current-limit
    set its own state implies (the non-smooth vector field itself, as a reference integrator
    needs it).

    Y is (B, n_src, n_src); mp (B, ng); outputs dX (B, n_states) and net (B, N_NET, ng).
    """
    ns = sgp.shape[1]
    ng = gp.shape[1]
    modes = np.zeros((N_MODES, ng))
    limited = np.zeros(ng, dtype=np.bool_)
    work = np.empty((5, ns + ng))
    for b in range(X.shape[0]):
        update_modes(X[b], ns, gp, sc, modes)
        Yc = Y[b]
        Yr, Yi = np.ascontiguousarray(Yc.real), np.ascontiguousarray(Yc.imag)
        update_limit_set(X[b], Yr, Yi, Yc, sgp, gp, sc, modes, limited, work)
        rhs(X[b], Yr, Yi, Yc, mp[b], sgp, gp, sc, modes, limited, dX[b], net[b], work)


@njit(cache=True)
def omega_rows(X: np.ndarray, mp: np.ndarray, sgp: np.ndarray, gp: np.ndarray, sc: np.ndarray) -> np.ndarray:
    """GFM frequency deviations (B, ng) [pu] of a batch of states, modes from each state."""
    ns = sgp.shape[1]
    ng = gp.shape[1]
    modes = np.zeros((N_MODES, ng))
    out = np.empty((X.shape[0], ng))
    for b in range(X.shape[0]):
        update_modes(X[b], ns, gp, sc, modes)
        for j in range(ng):
            out[b, j] = gfm_omega(X[b], j, ns, ng, mp[b], gp, sc, modes)
    return out
