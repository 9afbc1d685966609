"""The network interface: source voltages in, currents and terminal quantities out.

With sources behind impedances and constant-admittance loads the network is linear and
reduced to the internal source nodes (:mod:`gfm_env.network`), so the injected currents
are ``I = Y_red E``. A GFM whose current exceeds Imax becomes a current source that
injects Imax at the angle of its unlimited current (:func:`current_limit`). :func:`rhs`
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
    update_modes,
)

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
def current_limit(Yc: np.ndarray, E: np.ndarray, I: np.ndarray, ns: int, ng: int, gp: np.ndarray,
                  limited: np.ndarray) -> None:
    """Re-solve with every GFM over Imax as a current source; E and I are updated in place.

    A limited unit injects Imax at the angle its current had when it crossed the limit.
    It is represented by the virtual EMF that drives exactly that current, so the other
    units' currents and all voltages follow from the same reduced matrix. Units pushed
    over the limit by the re-solve join the set (a few passes at most).
    """
    n = ns + ng
    I_lim = np.zeros(ng, dtype=np.complex128)
    for j in range(ng):
        a = abs(I[ns + j])
        if a > gp[G_IMAX, j]:
            limited[j] = True
            I_lim[j] = I[ns + j] / a * gp[G_IMAX, j]
    for _ in range(ng):
        M = np.zeros((ng, ng), dtype=np.complex128)
        rhs_ = np.zeros(ng, dtype=np.complex128)
        for j in range(ng):
            if limited[j]:
                acc = I_lim[j]
                for s in range(ns):
                    acc -= Yc[ns + j, s] * E[s]
                rhs_[j] = acc
                for k in range(ng):
                    M[j, k] = Yc[ns + j, ns + k]
            else:
                M[j, j] = 1.0
                rhs_[j] = E[ns + j]
        Eg = np.linalg.solve(M, rhs_)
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


@njit(cache=True, fastmath=FASTMATH)
def rhs(x: np.ndarray, Yr: np.ndarray, Yi: np.ndarray, Yc: np.ndarray, mp: np.ndarray, sgp: np.ndarray,
        gp: np.ndarray, sc: np.ndarray, modes: np.ndarray, dx: np.ndarray, net: np.ndarray, work: np.ndarray) -> None:
    """dx/dt of one row for the limiter ``modes`` given (see :func:`gfm_env.devices.update_modes`).

    Args:
        x: Row state (n_states,).
        Yr, Yi, Yc: Reduced admittance: real part, imaginary part, complex (n_src, n_src).
        mp: Droop gain of each GFM (ng,).
        sgp, gp, sc: Packed device parameters (``ClassicalGenerator.pack``, ``REGFMA1.pack``).
        modes: Limiter modes (N_MODES, ng), held fixed by the caller.
        dx: Output (n_states,).
        net: Output (N_NET, ng): rows NET_P, NET_Q, NET_V, NET_LIMITED, NET_E.
        work: Scratch (5, ns + ng).
    """
    ns = sgp.shape[1]
    ng = gp.shape[1]
    n = ns + ng
    Er, Ei, Ir, Ii, vref = work[0], work[1], work[2], work[3], work[4]
    sg_emfs(x, sgp, Er, Ei)
    gfm_emfs(x, ns, gp, sc, modes, vref, Er, Ei, net[NET_E])
    matvec(Yr, Yi, Er, Ei, Ir, Ii)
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
        current_limit(Yc, E, I, ns, ng, gp, limited)
        for a in range(n):
            Er[a], Ei[a], Ir[a], Ii[a] = E[a].real, E[a].imag, I[a].real, I[a].imag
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
def rhs_rows(X: np.ndarray, Y: np.ndarray, mp: np.ndarray, sgp: np.ndarray, gp: np.ndarray, sc: np.ndarray,
             dX: np.ndarray, net: np.ndarray) -> None:
    """dx/dt of a batch of states (B, n_states), each with the limiter modes its own state
    implies (the non-smooth vector field itself, as a reference integrator needs it).

    Y is (B, n_src, n_src); mp (B, ng); outputs dX (B, n_states) and net (B, N_NET, ng).
    """
    ns = sgp.shape[1]
    ng = gp.shape[1]
    modes = np.zeros((N_MODES, ng))
    work = np.empty((5, ns + ng))
    for b in range(X.shape[0]):
        update_modes(X[b], ns, gp, sc, modes)
        Yc = Y[b]
        rhs(X[b], np.ascontiguousarray(Yc.real), np.ascontiguousarray(Yc.imag), Yc, mp[b], sgp, gp, sc, modes,
            dX[b], net[b], work)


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
