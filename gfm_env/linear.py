"""Small-signal analysis: Jacobian of the dynamics at equilibrium and its modes."""

from __future__ import annotations

import numpy as np

from gfm_env.devices import (
    GFM_STATES,
    HOLD_XPMAX,
    HOLD_XPMIN,
    HOLD_XQMAX,
    HOLD_XQMIN,
    HOLD_XV,
    N_MODES,
    XPMAX,
    XPMIN,
    XQMAX,
    XQMIN,
    XV,
)
from gfm_env.modes import update_modes
from gfm_env.scenarios import Disturbance
from gfm_env.simulator import System

#: The integrator state block each anti-windup hold mode freezes.
_HELD_BLOCK = {HOLD_XV: XV, HOLD_XPMAX: XPMAX, HOLD_XPMIN: XPMIN, HOLD_XQMAX: XQMAX, HOLD_XQMIN: XQMIN}


def held_states(system: System, x: np.ndarray | None = None) -> np.ndarray:
    """Which states are integrators held at their bound at ``x`` (default the equilibrium).

    At the equilibrium every inactive limiter's integrator (xpmax, xpmin, xqmax, xqmin of
    each GFM, and xv at Emax or Emin) sits on its bound with the anti-windup holding it.

    Returns:
        Boolean mask (n_states,).
    """
    x = np.ascontiguousarray(system.x0 if x is None else x, dtype=float)
    sgp, gp, sc = system.params
    ns, ng = system.n_sg, system.n_gfm
    modes = np.zeros((N_MODES, ng))
    update_modes(x, ns, gp, sc, modes)
    mask = np.zeros(system.n_states, dtype=bool)
    for mode, block in _HELD_BLOCK.items():
        mask[system.layout.block("gfm", GFM_STATES[block]).start + np.flatnonzero(modes[mode] > 0.0)] = True
    return mask


def jacobian(system: System, mp: float | np.ndarray, disturbance: Disturbance | None = None,
             t: float = 0.0, eps: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of the dynamics at the system's equilibrium.

    All 2n perturbed states go through one batched derivative call. The rows of the
    integrators held at their bound (:func:`held_states`) are zero: in the mode the
    equilibrium is in, a held integrator does not move. A central difference straddles
    the anti-windup's kink there (on one side the integrator is held, on the other it
    runs at k_i times the limiter's margin) and would put -k_i x margin / (2 eps) on the
    diagonal, -3.5e4 to -5e6 /s, eigenvalues of no mode of the system. Each held state
    gives an exact zero eigenvalue instead (left out, like the angle reference, by
    :func:`spectral_abscissa`).

    Args:
        system: System (its ``x0`` is the linearisation point).
        mp: Droop gain [pu], scalar or one per GFM.
        disturbance: Network configuration to linearise in (default: pre-event).
        t: Time of that configuration [s].
        eps: Perturbation [state units].
    """
    n = system.n_states
    Y = system.network_at(disturbance, t)
    X = np.repeat(system.x0[None], 2 * n, axis=0)
    X[np.arange(n), np.arange(n)] += eps
    X[n + np.arange(n), np.arange(n)] -= eps
    gains = np.broadcast_to(np.asarray(mp, float), (system.n_gfm,))
    F = system.derivatives(X, Y, np.repeat(gains[None], 2 * n, axis=0))
    J = ((F[:n] - F[n:]) / (2 * eps)).T
    J[held_states(system)] = 0.0
    return J


def modes(system: System, mp: float | np.ndarray, gfm_only: bool = False, **kwargs: object
          ) -> dict[str, np.ndarray]:
    """Oscillatory modes (Im > 0.1 rad/s) sorted from least to most damped.

    Args:
        system: System to linearise at its equilibrium.
        mp: Droop gain [pu].
        gfm_only: Keep only modes whose participation lies mostly (> 50 %) in GFM states
            (the inverter loops; the others are SG electromechanical modes).
        **kwargs: Passed to :func:`jacobian`.

    Returns:
        ``eig`` (complex eigenvalues [1/s]), ``freq_hz``, ``damping`` (ζ = -Re/|λ|) and
        ``gfm_share`` (participation of GFM states).
    """
    lam, V = np.linalg.eig(jacobian(system, mp, **kwargs))
    participation = np.abs(V * np.linalg.inv(V).T)
    participation /= participation.sum(axis=0, keepdims=True)
    share = participation[2 * system.n_sg:].sum(axis=0)
    keep = (lam.imag > 0.1) & ((share > 0.5) if gfm_only else True)
    osc, share = lam[keep], share[keep]
    zeta = -osc.real / np.abs(osc)
    order = np.argsort(zeta)
    return {"eig": osc[order], "freq_hz": osc.imag[order] / (2 * np.pi), "damping": zeta[order],
            "gfm_share": share[order]}


def spectral_abscissa(system: System, mp: float | np.ndarray, **kwargs: object) -> float:
    """Largest real part of the eigenvalues at equilibrium [1/s], the angle-reference
    eigenvalue (|λ| < 1e-4: every angle shifted together) left out; < 0 means stable."""
    lam = np.linalg.eigvals(jacobian(system, mp, **kwargs))
    return float(lam.real[np.abs(lam) > 1e-4].max())


def critical_gain(system: System, lo: float = 0.001, hi: float = 0.05, step: float = 0.001,
                  tol: float = 1e-5) -> float:
    """The smallest common droop gain at which the linearised system loses stability [pu].

    Scans ``lo``..``hi`` at ``step`` for the first gain with a positive spectral abscissa
    (:func:`spectral_abscissa`), then bisects that bracket to ``tol``.

    Returns:
        The critical gain, or ``inf`` if the system is stable over the whole scan.

    Raises:
        ValueError: ``lo``, ``hi``, ``step`` or ``tol`` out of range, or unstable at ``lo``.
    """
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"lo and hi must be finite with 0 < lo < hi, got lo={lo!r}, hi={hi!r}")
    if not (0 < step <= hi - lo and 0 < tol < step):
        raise ValueError(f"step must be in (0, hi - lo] and tol in (0, step), got step={step!r}, tol={tol!r}")
    if spectral_abscissa(system, lo) >= 0:
        raise ValueError(f"the system is already unstable at lo={lo}; lower lo")
    a = lo
    for b in np.arange(lo + step, hi + step / 2, step):
        if spectral_abscissa(system, b) >= 0:
            break
        a = b
    else:
        return float("inf")
    while b - a > tol:
        m = 0.5 * (a + b)
        a, b = (m, b) if spectral_abscissa(system, m) < 0 else (a, m)
    return float(0.5 * (a + b))
