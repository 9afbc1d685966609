"""Detailed machines and their controls, from PSS/E's block diagrams and DYR parameter order.

Each model is written once here, as compiled (numba) functions of one unit's state and
parameter vectors, so the reference integrator of :mod:`gfm_env.detailed` (and, next, the
batched engine) call the same equations. A model is a class holding its DYR numbers, the
checks on them (:class:`ModelError` names the record and the field), the derived constants
and the equilibrium (``init``); the compiled function is its ``derivatives``.

Machines (per unit on the machine base MBASE; currents out of the machine):

- **GENCLS**: a constant EMF behind X'd (the RAW's ZSORCE), the swing equation; H = 0 is
  PSS/E's infinite bus.
- **GENROU** (round rotor, PSS/E's quadratic saturation on |psi''|): states E'q, E'd,
  psi_kd, psi_kq, and the shaft's delta, omega. The stator is a sub-transient source
  psi''_q + j psi''_d behind R + jX''d (X''q = X''d), so it is one more source of the
  algebraic network, as GENCLS is.
- **GENROE**: GENROU with PSS/E's exponential saturation, Se = B x^A.
- **GENSAL** (salient pole, saturation on E'q): states E'q, psi_kd, psi''q and the shaft.
  Its saliency is in the transient and q-axis dynamics only: PSS/E's GENSAL also has
  X''q = X''d, so the stator is the same source behind R + jX''d and fits the network as
  it is (no dq-frame network interface, no iteration).

The equations are PowerSimulationsDynamics.jl's statement of PSS/E's models (BSD-3;
``RoundRotorQuadratic``, ``SalientPoleQuadratic``, ``SingleMass``), re-derived here; the
shaft follows PSS/E: electrical and mechanical torque (power over speed) and damping
D (omega - 1) on the machine base.

Controls (a machine without a record keeps its initial field voltage or mechanical
power, as PSS/E does):

- exciters **SEXS** (lead-lag, then K/(1 + sTE) with non-windup limits EMIN..EMAX; TE = 0
  bypasses the lag, as PSS/E does, with the output clipped), **ESAC1A**, **EXST1**,
  **ESST1A** (no UEL/OEL), **DC4B** (IEEE 421.5's PID regulator and DC exciter) and
  **IEEET1** (IEEE Type 1; KE = 0, PSS/E's "compute KE", is refused);
- governors **TGOV1** (1/R droop, valve lag T1 with non-windup limits VMIN..VMAX, lead-lag
  T2/T3, turbine damping Dt), **IEEEG1** (steam: rate- and position-limited valve, four
  stages; one machine's shaft), **IEESGO** (standard steam), **GAST** (gas turbine with its
  load limit) and **HYGOV** (hydro: transient droop, gate servo, penstock);
- stabiliser **IEEEST** (speed input, the filter (1 + A5 s + A6 s²)/((1 + A1 s + A2 s²)
  (1 + A3 s + A4 s²)), two lead-lags, washout KS·sT5/(1 + sT6), output limits LSMAX/LSMIN).

Non-windup limits hold a lag's state at its limit while the input drives it further
out (the state's derivative is set to zero), as in IEEE Std 421.5 and PSS/E.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

#: Synchronous speed [rad/s] for a 60 Hz case (:func:`omega_base` for another frequency).
OMEGA_B_60 = 2.0 * math.pi * 60.0
#: The swing equation: PSS/E's (power over speed, the default) or ANDES's (torque as power).
SWING_PSSE, SWING_TORQUE = 1.0, 0.0
SWINGS = {"psse": SWING_PSSE, "andes": SWING_TORQUE}
#: Below this a time constant counts as zero: PSS/E bypasses the block (a lag becomes its gain).
T_ZERO = 1e-9


class ModelError(ValueError):
    """A DYR record whose numbers a model cannot take; the message names the record and the field."""


def _check(where: str, model: str, names: tuple[str, ...], params: tuple[float, ...]) -> dict[str, float]:
    if len(params) < len(names):
        raise ModelError(f"{where}: {model} needs {len(names)} numbers ({', '.join(names)}), got {len(params)}")
    values = dict(zip(names, (float(p) for p in params)))
    for name, v in values.items():
        if not math.isfinite(v):
            raise ModelError(f"{where}: {model} field {name} is {v}, not a finite number")
    return values


def _positive(where: str, model: str, values: dict[str, float], *names: str) -> None:
    for name in names:
        if not values[name] > 0.0:
            raise ModelError(f"{where}: {model} field {name} must be > 0, got {values[name]}")


def _bypassable(where: str, model: str, values: dict[str, float], *names: str) -> None:
    """Time constants and gains that may be 0 (PSS/E then bypasses their block), not negative."""
    for name in names:
        if values[name] < 0.0:
            raise ModelError(f"{where}: {model} field {name} must be >= 0 (0 bypasses its block), got {values[name]}")


def _proper(where: str, model: str, values: dict[str, float], lead: str, lag: str) -> None:
    """A lead-lag whose lag is 0 must have no lead: it would be a pure derivative."""
    if values[lag] == 0.0 and values[lead] != 0.0:
        raise ModelError(f"{where}: {model} lead-lag {lead} = {values[lead]} with {lag} = 0 is a pure derivative")


def _filtered(where: str, model: str, values: dict[str, float], gain: str, tc: str,
              what: str = "rate feedback") -> None:
    """A derivative path k s/(1 + sT) with a gain needs its filter T > 0."""
    if values[gain] != 0.0 and values[tc] == 0.0:
        raise ModelError(f"{where}: {model} {what} {gain} = {values[gain]} needs {tc} > 0")


def exciter_saturation(values: dict[str, float], where: str, model: str) -> tuple[float, float]:
    """(A, B) of an exciter's quadratic saturation through (E1, SE(E1)) and (E2, SE(E2));
    none when E1 or SE(E1) is 0."""
    if values["SE(E1)"] == 0.0 or values["E1"] == 0.0:
        return 0.0, 0.0
    return quadratic_saturation(values["SE(E1)"], values["SE(E2)"], where, model, values["E1"], values["E2"])


def _ordered(where: str, model: str, values: dict[str, float], low: str, high: str) -> None:
    if values[high] < values[low]:
        raise ModelError(f"{where}: {model} limits {high} = {values[high]} < {low} = {values[low]}")


def quadratic_saturation(s10: float, s12: float, where: str = "", model: str = "GENROU", e1: float = 1.0,
                         e2: float = 1.2) -> tuple[float, float]:
    """PSS/E's quadratic saturation Se(x) = B (x - A)² / x through Se(1.0) = S10 and
    Se(1.2) = S12: the coefficients (A, B); (0, 0) when S10 = 0, PSS/E's "no saturation"
    (S12 is then ignored, as in the golden GENROU_NO_SAT case: S10 = 0, S12 = 1).

    Raises:
        ModelError: S10 or S12 negative, or not increasing (0 < S10 < S12 · 1.2 needed).
    """
    if s10 == 0.0 and s12 >= 0.0:
        return 0.0, 0.0
    if s10 < 0.0 or s12 < 0.0:
        raise ModelError(f"{where}: {model} saturation S(1.0) = {s10}, S(1.2) = {s12} must not be negative")
    if not (0.0 < e1 < e2 and 0.0 < s10 and e2 * s12 > e1 * s10):
        raise ModelError(f"{where}: {model} saturation points are not increasing: S({e1}) = {s10}, S({e2}) = {s12} "
                         f"(need 0 < S({e1}) and {e2} S({e2}) > {e1} S({e1}))")
    r = math.sqrt(e2 * s12 / (e1 * s10))
    a = (e2 - r * e1) / (1.0 - r)
    b = s10 * e1 / (e1 - a) ** 2
    return a, b


@njit(cache=True)
def saturation(x: float, a: float, b: float) -> float:
    """Se(x) = B (x - A)² / x above A, 0 below (PSS/E's quadratic saturation)."""
    if x <= a or b == 0.0:
        return 0.0
    return b * (x - a) * (x - a) / x


def exponential_saturation(s10: float, s12: float, where: str = "", model: str = "GENROE") -> tuple[float, float]:
    """PSS/E's exponential saturation Se(x) = B x^A through Se(1.0) = S10 and Se(1.2) = S12:
    (A, B); (0, 0) when S10 = 0 (no saturation).

    Raises:
        ModelError: S10 or S12 negative, or S12 not above S10.
    """
    if s10 == 0.0 and s12 >= 0.0:
        return 0.0, 0.0
    if not (0.0 < s10 < s12):
        raise ModelError(f"{where}: {model} saturation points are not increasing: S(1.0) = {s10}, S(1.2) = {s12} "
                         "(need 0 < S(1.0) < S(1.2))")
    return math.log(s12 / s10) / math.log(1.2), s10


@njit(cache=True)
def machine_saturation(x: float, a: float, b: float, kind: float) -> float:
    """Se(x): quadratic (kind 0, :func:`saturation`) or exponential B x^A (kind 1, GENROE)."""
    if kind == 1.0:
        return b * x ** a if x > 0.0 and b != 0.0 else 0.0
    return saturation(x, a, b)


# -- the shaft -------------------------------------------------------------------------------------
@njit(cache=True)
def shaft(omega: float, te: float, pm: float, h: float, d: float, wb: float, swing: float) -> tuple[float, float]:
    """d delta/dt, d omega/dt of one mass (omega in pu of synchronous speed): PSS/E's swing
    equation 2H domega/dt = (Pm - D (omega - 1)) / omega - Te, with Te the air-gap torque,
    all on the machine base. (Measured on the golden traces: GENROU's delta is 7e-5 rad from
    PSS/E's with it, 8e-4 with Pm - D dw - Te; GENCLS with Te = Pe / omega 1.4e-4 at PSS/E's step.)
    ``swing`` = :data:`SWING_TORQUE` is ANDES's convention instead (the ANDES cross-checks)."""
    if h == 0.0:  # PSS/E's infinite bus
        return 0.0, 0.0
    dw = omega - 1.0
    if swing == SWING_TORQUE:  # ANDES's: torque taken as power, 2H domega/dt = Pm - Te - D (omega - 1)
        return wb * dw, (pm - te - d * dw) / (2.0 * h)
    return wb * dw, ((pm - d * dw) / omega - te) / (2.0 * h)


# -- GENROU ----------------------------------------------------------------------------------------
# p: Tdo', Tdo'', Tqo', Tqo'', H, D, Xd, Xq, X'd, X'q, X''d, Xl, S10, S12, then
#    R, gd1, gq1, gd2, gq2, gqd, A, B, the saturation's kind (derived by GENROU.pack; GENROE: 1)
# x: delta, omega, Eq', Ed', psi_kd, psi_kq
@njit(cache=True)
def genrou_source(x: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """The sub-transient source ed + j eq in the dq frame (d the real axis): psi''_q + j psi''_d."""
    gd1, gq1, gd2 = p[15], p[16], p[17]
    psi_d = gd1 * x[2] + gd2 * (p[8] - p[11]) * x[4]
    psi_q = gq1 * x[3] + (1.0 - gq1) * x[5]
    return psi_q, psi_d


@njit(cache=True)
def genrou_field(x: np.ndarray, p: np.ndarray, id_: float) -> float:
    """Xad·Ifd, the field current in the exciter's per unit (what ESAC1A and EXST1 read)."""
    xd, xdp, gd1, gd2, sa, sb = p[6], p[8], p[15], p[17], p[20], p[21]
    psi_q, psi_d = genrou_source(x, p)
    se = machine_saturation(math.sqrt(psi_d * psi_d + psi_q * psi_q), sa, sb, p[22])
    return x[2] + (xd - xdp) * (gd1 * id_ - gd2 * x[4] + gd2 * x[2]) + se * psi_d


@njit(cache=True)
def genrou_derivatives(x: np.ndarray, p: np.ndarray, id_: float, iq: float, efd: float, pm: float,
                       wb: float, swing: float, dx: np.ndarray) -> float:
    """dx/dt of GENROU given the stator current (id, iq) on the machine base; returns Te."""
    tdo, tdoo, tqo, tqoo, h, d, xq, xdp, xqp = p[0], p[1], p[2], p[3], p[4], p[5], p[7], p[8], p[9]
    xl = p[11]
    gq1, gq2, gqd, sa, sb = p[16], p[18], p[19], p[20], p[21]
    eqp, edp, psikd, psikq = x[2], x[3], x[4], x[5]
    psi_q, psi_d = genrou_source(x, p)
    psi = math.sqrt(psi_d * psi_d + psi_q * psi_q)
    se = machine_saturation(psi, sa, sb, p[22])
    xad_ifd = genrou_field(x, p, id_)
    xaq_i1q = edp + (xq - xqp) * (gq2 * edp - gq2 * psikq - gq1 * iq) + se * psi_q * gqd
    te = psi_q * id_ + psi_d * iq  # the air-gap power Re(E'' conj(I)), E'' = psi''_q + j psi''_d
    dx[0], dx[1] = shaft(x[1], te, pm, h, d, wb, swing)
    dx[2] = (efd - xad_ifd) / tdo
    dx[3] = -xaq_i1q / tqo
    dx[4] = (-psikd + eqp - (xdp - xl) * id_) / tdoo
    dx[5] = (-psikq + edp + (xqp - xl) * iq) / tqoo
    return te


# -- GENSAL ----------------------------------------------------------------------------------------
# p: Tdo', Tdo'', Tqo'', H, D, Xd, Xq, X'd, X''d, Xl, S10, S12, then R, gd1, gq1, gd2, A, B
# x: delta, omega, Eq', psi_kd, psi''_q
@njit(cache=True)
def gensal_source(x: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """The sub-transient source ed + j eq in the dq frame: -psi''_q + j psi''_d (GENSAL's psi''_q
    state has the opposite sign to GENROU's)."""
    return -x[4], p[13] * x[2] + p[14] * x[3]


@njit(cache=True)
def gensal_field(x: np.ndarray, p: np.ndarray, id_: float) -> float:
    """Xad·Ifd of GENSAL."""
    xd, xdp, xl, gd2, sa, sb = p[5], p[7], p[9], p[15], p[16], p[17]
    eqp = x[2]
    return eqp + saturation(eqp, sa, sb) * eqp + (xd - xdp) * (id_ + gd2 * (eqp - x[3] - (xdp - xl) * id_))


@njit(cache=True)
def gensal_derivatives(x: np.ndarray, p: np.ndarray, id_: float, iq: float, efd: float, pm: float,
                       wb: float, swing: float, dx: np.ndarray) -> float:
    """dx/dt of GENSAL given the stator current (id, iq) on the machine base; returns Te."""
    tdo, tdoo, tqoo, h, d, xq, xdp, xdpp, xl = p[0], p[1], p[2], p[3], p[4], p[6], p[7], p[8], p[9]
    eqp, psikd = x[2], x[3]
    ed, psi_d = gensal_source(x, p)
    psi_q = x[4]
    xad_ifd = gensal_field(x, p, id_)
    te = ed * id_ + psi_d * iq
    dx[0], dx[1] = shaft(x[1], te, pm, h, d, wb, swing)
    dx[2] = (efd - xad_ifd) / tdo
    dx[3] = (-psikd + eqp - (xdp - xl) * id_) / tdoo
    dx[4] = (-psi_q - (xq - xdpp) * iq) / tqoo
    return te


# -- GENCLS ----------------------------------------------------------------------------------------
# p: H, D, then E (the EMF behind X'd, from the power flow)    x: delta, omega
@njit(cache=True)
def gencls_derivatives(x: np.ndarray, p: np.ndarray, id_: float, iq: float, efd: float, pm: float,
                       wb: float, swing: float, dx: np.ndarray) -> float:
    """dx/dt of GENCLS; its EMF E sits on the q axis (ed = 0, eq = E). E is a constant voltage,
    not a flux, so its torque is the air-gap power over speed."""
    te = p[2] * iq / x[1] if swing == SWING_PSSE else p[2] * iq
    dx[0], dx[1] = shaft(x[1], te, pm, p[0], p[1], wb, swing)
    return te


# -- controls --------------------------------------------------------------------------------------
@njit(cache=True)
def lag_nonwindup(x: float, u: float, k: float, t: float, lo: float, hi: float) -> float:
    """d/dt of k/(1 + sT) with its state held within [lo, hi] (non-windup)."""
    dxdt = (k * u - x) / t
    if (x >= hi and dxdt > 0.0) or (x <= lo and dxdt < 0.0):
        return 0.0
    return dxdt


@njit(cache=True)
def clip(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


# SEXS p: TA/TB, TB, K, TE, EMIN, EMAX, then Vref      x: lead-lag state, Efd state
@njit(cache=True)
def sexs_derivatives(x: np.ndarray, p: np.ndarray, vt: float, vs: float, dx: np.ndarray) -> float:
    """dx/dt of SEXS; returns Efd. The lead-lag (1 + sTA)/(1 + sTB) as x' = (u - x)/TB, out
    = TA/TB u + (1 - TA/TB) x."""
    ratio, tb, k, te, emin, emax, vref = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    u = vref - vt + vs
    dx[0] = (u - x[0]) / tb
    y = ratio * u + (1.0 - ratio) * x[0]
    dx[1], efd = _regulator(x[1], y, k, te, emin, emax)
    return efd


# TGOV1 p: R, T1, VMAX, VMIN, T2, T3, Dt, then Pref    x: valve, lead-lag state
@njit(cache=True)
def tgov1_derivatives(x: np.ndarray, p: np.ndarray, omega: float, dx: np.ndarray) -> float:
    """dx/dt of TGOV1; returns Pm. Valve (Pref - dω)/R through 1/(1 + sT1) within VMIN..VMAX
    (non-windup), then (1 + sT2)/(1 + sT3), minus Dt dω."""
    r, t1, vmax, vmin, t2, t3, dt, pref = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]
    dw = omega - 1.0
    dx[0] = lag_nonwindup(x[0], (pref - dw) / r, 1.0, t1, vmin, vmax)
    valve = clip(x[0], vmin, vmax)
    dx[1] = (valve - x[1]) / t3
    return (t2 / t3) * valve + (1.0 - t2 / t3) * x[1] - dt * dw


# IEEEST p: A1..A6, T1..T6, KS, LSMAX, LSMIN, VCU, VCL
# x: filter (4 states: two second-order sections in controllable form), lead-lag 1, lead-lag 2, washout
@njit(cache=True)
def _second_order(x1: float, x2: float, u: float, a: float, b: float, c: float, d: float
                  ) -> tuple[float, float, float]:
    """(1 + c s + d s²)/(1 + a s + b s²) with u in: (dx1, dx2, y). b = 0 reduces to
    (1 + c s)/(1 + a s) on x1 alone (d must then be 0); a = b = 0 passes u through."""
    if b > T_ZERO:
        dx1 = x2
        dx2 = (u - x1 - a * x2) / b
        return dx1, dx2, (d / b) * u + (1.0 - d / b) * x1 + (c - d * a / b) * x2
    if a > T_ZERO:
        return (u - x1) / a, 0.0, (c / a) * u + (1.0 - c / a) * x1
    return 0.0, 0.0, u


@njit(cache=True)
def _lead_lag(x: float, u: float, tn: float, td: float) -> tuple[float, float]:
    """(1 + s tn)/(1 + s td): (dx, y); td = 0 passes u through (PSS/E's bypass)."""
    if td < T_ZERO:
        return 0.0, u
    return (u - x) / td, (tn / td) * u + (1.0 - tn / td) * x


@njit(cache=True)
def _transducer(x: float, vt: float, tr: float) -> tuple[float, float]:
    """1/(1 + sTR) on the terminal voltage: (dx, Vm); TR = 0 passes Vt through."""
    if tr >= T_ZERO:
        return (vt - x) / tr, x
    return 0.0, vt


@njit(cache=True)
def _regulator(x: float, u: float, k: float, t: float, lo: float, hi: float) -> tuple[float, float]:
    """k/(1 + sT) with non-windup limits lo..hi: (dx, y); T = 0 is the limited gain k u."""
    if t >= T_ZERO:
        return lag_nonwindup(x, u, k, t, lo, hi), clip(x, lo, hi)
    return 0.0, clip(k * u, lo, hi)


@njit(cache=True)
def _lag_or_bypass(x: float, u: float, k: float, t: float) -> tuple[float, float]:
    """k/(1 + sT): (dx, y); T = 0 is the gain k u (PSS/E's bypass)."""
    if t >= T_ZERO:
        return (k * u - x) / t, x
    return 0.0, k * u


@njit(cache=True)
def ieeest_derivatives(x: np.ndarray, p: np.ndarray, u: float, vt: float, dx: np.ndarray) -> float:
    """dx/dt of IEEEST with input u (the speed deviation); returns Vs."""
    a1, a2, a3, a4, a5, a6 = p[0], p[1], p[2], p[3], p[4], p[5]
    t1, t2, t3, t4, t5, t6 = p[6], p[7], p[8], p[9], p[10], p[11]
    ks, lsmax, lsmin, vcu, vcl = p[12], p[13], p[14], p[15], p[16]
    # (1 + A5 s + A6 s²) / ((1 + A1 s + A2 s²)(1 + A3 s + A4 s²)): section 1 = (1 + A5 s + A6 s²)/
    # (1 + A1 s + A2 s²), section 2 = 1/(1 + A3 s + A4 s²)
    dx[0], dx[1], y1 = _second_order(x[0], x[1], u, a1, a2, a5, a6)
    dx[2], dx[3], y2 = _second_order(x[2], x[3], y1, a3, a4, 0.0, 0.0)
    dx[4], y3 = _lead_lag(x[4], y2, t1, t2)
    dx[5], y4 = _lead_lag(x[5], y3, t3, t4)
    # washout KS s T5 / (1 + s T6): state x6 follows KS y4 with T6, out = T5/T6 (KS y4 - x6)
    dx[6] = (ks * y4 - x[6]) / t6
    y5 = (t5 / t6) * (ks * y4 - x[6])
    vs = clip(y5, lsmin, lsmax)
    if (vcu > 0.0 and vt > vcu) or (vcl > 0.0 and vt < vcl):
        return 0.0
    return vs


@njit(cache=True)
def _high_pass(x: float, u: float, k: float, t: float) -> tuple[float, float]:
    """k s/(1 + sT): (dx, y) with x' = (u - x)/T, y = k/T (u - x); k = 0 or T = 0: no output."""
    if t < T_ZERO or k == 0.0:
        return 0.0, 0.0
    return (u - x) / t, (k / t) * (u - x)


@njit(cache=True)
def rectifier(i_n: float) -> float:
    """FEX(IN), the rectifier regulation of the AC exciters (IEEE 421.5)."""
    if i_n <= 0.0:
        return 1.0
    if i_n <= 0.433:
        return 1.0 - 0.577 * i_n
    if i_n < 0.75:
        return math.sqrt(0.75 - i_n * i_n)
    if i_n <= 1.0:
        return 1.732 * (1.0 - i_n)
    return 0.0


# ESAC1A p: TR, TB, TC, KA, TA, VAMAX, VAMIN, TE, KF, TF, KC, KD, KE, E1, SE(E1), E2, SE(E2), VRMAX, VRMIN,
#           then A, B (the exciter's saturation), Vref
# x: Vm (transducer), lead-lag, VA, VE, rate feedback
@njit(cache=True)
def esac1a_derivatives(x: np.ndarray, p: np.ndarray, vt: float, vs: float, ifd: float, dx: np.ndarray) -> float:
    """dx/dt of ESAC1A (IEEE 421.5 AC1A; no OEL/UEL); returns Efd."""
    tr, tb, tc, ka, ta, vamax, vamin, te = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]
    kf, tf, kc, kd, ke, vrmax, vrmin, sa, sb, vref = p[8], p[9], p[10], p[11], p[12], p[17], p[18], p[19], p[20], p[21]
    ve = max(x[3], 1e-9)
    vfe = kd * ifd + ke * ve + saturation(ve, sa, sb) * ve
    efd = ve * rectifier(kc * ifd / ve)
    dx[0], vm = _transducer(x[0], vt, tr)
    dx[4], vf = _high_pass(x[4], vfe, kf, tf)
    dx[1], y = _lead_lag(x[1], vref + vs - vm - vf, tc, tb)
    dx[2], va = _regulator(x[2], y, ka, ta, vamin, vamax)
    vr = clip(va, vrmin, vrmax)
    dx[3] = (vr - vfe) / te
    if x[3] <= 0.0 and dx[3] < 0.0:  # VE >= 0
        dx[3] = 0.0
    return efd


# EXST1 p: TR, VIMAX, VIMIN, TC, TB, KA, TA, VRMAX, VRMIN, KC, KF, TF, then Vref
# x: Vm, lead-lag, VR, rate feedback
@njit(cache=True)
def exst1_derivatives(x: np.ndarray, p: np.ndarray, vt: float, vs: float, ifd: float, dx: np.ndarray) -> float:
    """dx/dt of EXST1 (IEEE ST1; the output limits Vt·VRMAX - KC·Ifd, Vt·VRMIN); returns Efd."""
    tr, vimax, vimin, tc, tb, ka, ta, vrmax, vrmin, kc, kf, tf, vref = (p[0], p[1], p[2], p[3], p[4], p[5], p[6],
                                                                        p[7], p[8], p[9], p[10], p[11], p[12])
    dx[0], vm = _transducer(x[0], vt, tr)
    dx[3], vf = _high_pass(x[3], x[2], kf, tf)
    dx[1], y = _lead_lag(x[1], clip(vref + vs - vm - vf, vimin, vimax), tc, tb)
    dx[2], vr = _lag_or_bypass(x[2], y, ka, ta)
    return clip(vr, vt * vrmin, vt * vrmax - kc * ifd)


# ESST1A p: TR, VIMAX, VIMIN, TC, TB, TC1, TB1, KA, TA, VAMAX, VAMIN, VRMAX, VRMIN, KC, KF, TF, KLR, ILR,
#           then VOS, Vref
# x: Vm, lead-lag 1, lead-lag 2, VA, rate feedback
@njit(cache=True)
def esst1a_derivatives(x: np.ndarray, p: np.ndarray, vt: float, vs: float, ifd: float, dx: np.ndarray) -> float:
    """dx/dt of ESST1A (IEEE ST1A, no UEL/OEL; VOS = 1 adds the stabiliser at the voltage
    reference, 2 after the regulator); returns Efd."""
    tr, vimax, vimin, tc, tb, tc1, tb1, ka, ta = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]
    vamax, vamin, vrmax, vrmin, kc, kf, tf, klr, ilr = p[9], p[10], p[11], p[12], p[13], p[14], p[15], p[16], p[17]
    vos, vref = p[18], p[19]
    dx[0], vm = _transducer(x[0], vt, tr)
    limiter = max(klr * (ifd - ilr), 0.0)
    va = clip(x[3], vamin, vamax)
    va_sum = va - limiter + (vs if vos == 2.0 else 0.0)
    dx[4], vf = _high_pass(x[4], va_sum, kf, tf)
    u = clip(vref + (vs if vos == 1.0 else 0.0) - vm - vf, vimin, vimax)
    dx[1], y1 = _lead_lag(x[1], u, tc, tb)
    dx[2], y2 = _lead_lag(x[2], y1, tc1, tb1)
    dx[3] = lag_nonwindup(x[3], y2, ka, ta, vamin, vamax)
    return clip(va_sum, vt * vrmin, vt * vrmax - kc * ifd)


# DC4B p: TR, KP, KI, KD, TD, VRMAX, VRMIN, KA, TA, KE, TE, KF, TF, VEMIN, E1, SE(E1), E2, SE(E2),
#         then A, B (the exciter's saturation), Vref
# x: Vm, PID integrator, PID derivative filter, VR, EFD, rate feedback
@njit(cache=True)
def dc4b_derivatives(x: np.ndarray, p: np.ndarray, vt: float, vs: float, dx: np.ndarray) -> float:
    """dx/dt of DC4B (IEEE 421.5 DC4B, no OEL/UEL); returns Efd. The PID KP + KI/s +
    sKD/(1 + sTD) on the error, KA/(1 + sTA) with non-windup limits VRMIN..VRMAX, the DC
    exciter TE dEFD/dt = VR - (KE + SE(EFD)) EFD with EFD >= VEMIN, rate feedback
    sKF/(1 + sTF) of EFD."""
    tr, kp, ki, kd, td, vrmax, vrmin, ka, ta = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]
    ke, te, kf, tf, vemin, sa, sb, vref = p[9], p[10], p[11], p[12], p[13], p[18], p[19], p[20]
    dx[0], vm = _transducer(x[0], vt, tr)
    efd = x[4]
    dx[5], vf = _high_pass(x[5], efd, kf, tf)
    err = vref + vs - vm - vf
    dx[1] = ki * err
    dx[2], yd = _high_pass(x[2], err, kd, td)
    pid = kp * err + x[1] + yd
    dx[3], vr = _regulator(x[3], pid, ka, ta, vrmin, vrmax)
    dx[4] = (vr - (ke + saturation(efd, sa, sb)) * efd) / te
    if efd <= vemin and dx[4] < 0.0:
        dx[4] = 0.0
    return efd


# IEEET1 p: TR, KA, TA, VRMAX, VRMIN, KE, TE, KF, TF, SWITCH, E1, SE(E1), E2, SE(E2), then A, B, Vref
# x: Vm, VR, EFD, rate feedback
@njit(cache=True)
def ieeet1_derivatives(x: np.ndarray, p: np.ndarray, vt: float, vs: float, dx: np.ndarray) -> float:
    """dx/dt of IEEET1 (IEEE Type 1: KA/(1 + sTA) with non-windup limits VRMIN..VRMAX, the
    exciter TE dEFD/dt = VR - (KE + SE(EFD)) EFD, rate feedback sKF/(1 + sTF)); returns Efd."""
    tr, ka, ta, vrmax, vrmin, ke, te, kf, tf = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]
    sa, sb, vref = p[14], p[15], p[16]
    dx[0], vm = _transducer(x[0], vt, tr)
    efd = x[2]
    dx[3], vf = _high_pass(x[3], efd, kf, tf)
    u = vref + vs - vm - vf
    dx[1], vr = _regulator(x[1], u, ka, ta, vrmin, vrmax)
    dx[2] = (vr - (ke + saturation(efd, sa, sb)) * efd) / te
    return efd


# IEEEG1 p: K, T1, T2, T3, UO, UC, PMAX, PMIN, T4, K1, K2, T5, K3, K4, T6, K5, K6, T7, K7, K8, then Pref
# x: lead-lag, valve, the four turbine stages
@njit(cache=True)
def ieeeg1_derivatives(x: np.ndarray, p: np.ndarray, omega: float, dx: np.ndarray) -> float:
    """dx/dt of IEEEG1 on one machine (its high-pressure shaft: K1, K3, K5, K7); returns Pm.
    The droop K (1 + sT2)/(1 + sT1) on the speed error, the valve's rate (within UC..UO) and
    position (non-windup within PMIN..PMAX), four lags T4..T7 (0 bypasses a lag)."""
    k, t1, t2, t3, uo, uc, pmax, pmin = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]
    dx[0], y = _lead_lag(x[0], -(omega - 1.0), t2, t1)
    rate = clip((k * y + p[20] - x[1]) / t3, uc, uo)
    dx[1] = rate
    if (x[1] >= pmax and rate > 0.0) or (x[1] <= pmin and rate < 0.0):
        dx[1] = 0.0
    u = clip(x[1], pmin, pmax)
    pm = 0.0
    for s, (t, kh) in enumerate(((p[8], p[9]), (p[11], p[12]), (p[14], p[15]), (p[17], p[18]))):
        dx[2 + s], u = _lag_or_bypass(x[2 + s], u, 1.0, t)
        pm += kh * u
    return pm


# IEESGO p: T1, T2, T3, T4, T5, T6, K1, K2, K3, PMAX, PMIN, then Pref    x: F1, F2, F3, F4, F5
@njit(cache=True)
def ieesgo_derivatives(x: np.ndarray, p: np.ndarray, omega: float, dx: np.ndarray) -> float:
    """dx/dt of IEESGO (IEEE standard steam governor); returns Pm. K1/(1 + sT1) on the speed
    deviation, (1 + sT2)/(1 + sT3), the valve Pref - that within PMIN..PMAX, the inlet lag T4,
    the reheater K2/(1 + sT5), the crossover K3/(1 + sT6); Pm = (1 - K2) F3 + (1 - K3) F4 + F5."""
    t1, t2, t3, t4, t5, t6, k1, k2, k3, pmax, pmin, pref = (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8],
                                                           p[9], p[10], p[11])
    dx[0], u = _lag_or_bypass(x[0], omega - 1.0, k1, t1)
    dx[1], y = _lead_lag(x[1], u, t2, t3)
    dx[2], f3 = _lag_or_bypass(x[2], clip(pref - y, pmin, pmax), 1.0, t4)
    dx[3], f4 = _lag_or_bypass(x[3], f3, k2, t5)
    dx[4], f5 = _lag_or_bypass(x[4], f4, k3, t6)
    return (1.0 - k2) * f3 + (1.0 - k3) * f4 + f5


# GAST p: R, T1, T2, T3, AT, KT, VMAX, VMIN, Dt, then Pref    x: valve, fuel, exhaust temperature
@njit(cache=True)
def gast_derivatives(x: np.ndarray, p: np.ndarray, omega: float, dx: np.ndarray) -> float:
    """dx/dt of GAST (gas turbine); returns Pm. The droop (Pref - dω)/R, the load limit
    AT + KT (AT - temperature) as a low-value gate, the valve 1/(1 + sT1) within VMIN..VMAX
    (non-windup), the fuel 1/(1 + sT2), the exhaust temperature 1/(1 + sT3); Pm = fuel - Dt dω."""
    r, t1, t2, t3, at, kt, vmax, vmin, dt, pref = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9]
    dw = omega - 1.0
    demand = min((pref - dw) / r, at + kt * (at - x[2]))
    dx[0] = lag_nonwindup(x[0], demand, 1.0, t1, vmin, vmax)
    dx[1] = (clip(x[0], vmin, vmax) - x[1]) / t2
    dx[2] = (x[1] - x[2]) / t3
    return x[1] - dt * dw


# HYGOV p: R, r, Tr, Tf, Tg, VELM, GMAX, GMIN, TW, At, Dturb, qNL, then Pref
# x: filter, PI (gate set-point), gate, water flow
@njit(cache=True)
def hygov_derivatives(x: np.ndarray, p: np.ndarray, omega: float, dx: np.ndarray) -> float:
    """dx/dt of HYGOV; returns Pm. The transient droop (1 + sTr)/(r Tr s) as a PI with
    non-windup limits GMIN..GMAX and its rate within ±VELM, the gate servo 1/(1 + sTg), the
    penstock and turbine (flow q, head h = (q/g)², Pm = At h (q - qNL) - Dturb dω g)."""
    rr, r, tr, tf, tg, velm, gmax, gmin, tw, at, dturb, qnl, pref = (p[0], p[1], p[2], p[3], p[4], p[5], p[6],
                                                                     p[7], p[8], p[9], p[10], p[11], p[12])
    dw = omega - 1.0
    kp, ki = 1.0 / r, 1.0 / (r * tr)
    c = kp * x[0] + x[1]
    dxi = ki * x[0]
    if (c >= gmax and dxi > 0.0) or (c <= gmin and dxi < 0.0):
        dxi = 0.0
    c = clip(c, gmin, gmax)
    dx[1] = clip(dxi, -velm, velm)
    dx[0] = (pref - dw - rr * c - x[0]) / tf
    dx[2] = (c - x[2]) / tg
    g = x[2]
    h = (x[3] / g) ** 2
    dx[3] = (1.0 - h) / tw
    return at * h * (x[3] - qnl) - dturb * dw * g


# -- the model classes: DYR numbers, checks, packing -------------------------------------------------
@dataclass(frozen=True)
class Machine:
    """A machine model's DYR numbers (machine base) and where they came from."""

    values: dict[str, float]
    where: str = ""

    NAMES: ClassVar[tuple[str, ...]] = ()
    MODEL: ClassVar[str] = ""
    STATES: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def from_dyr(cls, params: tuple[float, ...], where: str = "") -> Machine:
        values = _check(where, cls.MODEL, cls.NAMES, params)
        cls.validate(values, where)
        return cls(values, where)

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        pass

    @property
    def h(self) -> float:
        return self.values["H"]

    @property
    def xpp(self) -> float:
        """The source reactance of the stator (X''d; X'd for GENCLS)."""
        raise NotImplementedError


@dataclass(frozen=True)
class GENROU(Machine):
    MODEL: ClassVar[str] = "GENROU"
    NAMES: ClassVar[tuple[str, ...]] = ("T'do", "T''do", "T'qo", "T''qo", "H", "D", "Xd", "Xq", "X'd", "X'q", "X''d",
                                        "Xl", "S(1.0)", "S(1.2)")
    STATES: ClassVar[tuple[str, ...]] = ("delta", "omega", "Eq'", "Ed'", "psi_kd", "psi_kq")

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _positive(where, cls.MODEL, v, "T'do", "T''do", "T'qo", "T''qo", "X''d")
        if v["H"] < 0.0:
            raise ModelError(f"{where}: {cls.MODEL} field H must be >= 0, got {v['H']}")
        if not (v["Xd"] >= v["X'd"] >= v["X''d"] > v["Xl"] >= 0.0 and v["Xq"] >= v["X'q"] >= v["X''d"]):
            raise ModelError(f"{where}: {cls.MODEL} reactances must satisfy Xd >= X'd >= X''d > Xl >= 0 and "
                             f"Xq >= X'q >= X''d; got {', '.join(f'{k} = {v[k]}' for k in cls.NAMES[6:12])}")
        cls.saturation(v, where)

    @classmethod
    def saturation(cls, v: dict[str, float], where: str) -> tuple[float, float]:
        return quadratic_saturation(v["S(1.0)"], v["S(1.2)"], where, cls.MODEL)

    SATURATION_KIND: ClassVar[float] = 0.0

    @property
    def xpp(self) -> float:
        return self.values["X''d"]

    def pack(self, r: float = 0.0) -> np.ndarray:
        v = self.values
        xdp, xqp, xpp, xl = v["X'd"], v["X'q"], v["X''d"], v["Xl"]
        a, b = self.saturation(v, self.where)
        derived = (r, (xpp - xl) / (xdp - xl), (xpp - xl) / (xqp - xl), (xdp - xpp) / (xdp - xl) ** 2,
                   (xqp - xpp) / (xqp - xl) ** 2, (v["Xq"] - xl) / (v["Xd"] - xl), a, b, self.SATURATION_KIND)
        return np.array([v[n] for n in self.NAMES] + list(derived))


@dataclass(frozen=True)
class GENROE(GENROU):
    """GENROU with PSS/E's exponential saturation, Se(x) = B x^A on |psi''|."""

    MODEL: ClassVar[str] = "GENROE"
    SATURATION_KIND: ClassVar[float] = 1.0

    @classmethod
    def saturation(cls, v: dict[str, float], where: str) -> tuple[float, float]:
        return exponential_saturation(v["S(1.0)"], v["S(1.2)"], where, cls.MODEL)


@dataclass(frozen=True)
class GENSAL(Machine):
    MODEL: ClassVar[str] = "GENSAL"
    NAMES: ClassVar[tuple[str, ...]] = ("T'do", "T''do", "T''qo", "H", "D", "Xd", "Xq", "X'd", "X''d", "Xl", "S(1.0)",
                                        "S(1.2)")
    STATES: ClassVar[tuple[str, ...]] = ("delta", "omega", "Eq'", "psi_kd", "psi''q")

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _positive(where, cls.MODEL, v, "T'do", "T''do", "T''qo", "X''d")
        if v["H"] < 0.0:
            raise ModelError(f"{where}: GENSAL field H must be >= 0, got {v['H']}")
        if not (v["Xd"] >= v["X'd"] >= v["X''d"] > v["Xl"] >= 0.0 and v["Xq"] >= v["X''d"]):
            raise ModelError(f"{where}: GENSAL reactances must satisfy Xd >= X'd >= X''d > Xl >= 0 and Xq >= X''d; "
                             f"got {', '.join(f'{k} = {v[k]}' for k in cls.NAMES[5:10])}")
        quadratic_saturation(v["S(1.0)"], v["S(1.2)"], where, cls.MODEL)

    @property
    def xpp(self) -> float:
        return self.values["X''d"]

    def pack(self, r: float = 0.0) -> np.ndarray:
        v = self.values
        xdp, xpp, xl = v["X'd"], v["X''d"], v["Xl"]
        a, b = quadratic_saturation(v["S(1.0)"], v["S(1.2)"], self.where, self.MODEL)
        derived = (r, (xpp - xl) / (xdp - xl), (xdp - xpp) / (xdp - xl), (xdp - xpp) / (xdp - xl) ** 2, a, b)
        return np.array([v[n] for n in self.NAMES] + list(derived))


@dataclass(frozen=True)
class GENCLS(Machine):
    MODEL: ClassVar[str] = "GENCLS"
    NAMES: ClassVar[tuple[str, ...]] = ("H", "D")
    STATES: ClassVar[tuple[str, ...]] = ("delta", "omega")
    xsource: float = 0.0

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        if v["H"] < 0.0:
            raise ModelError(f"{where}: GENCLS field H must be >= 0, got {v['H']}")

    @property
    def xpp(self) -> float:
        return self.xsource

    def pack(self, e: float) -> np.ndarray:
        return np.array([self.values["H"], self.values["D"], e])


@dataclass(frozen=True)
class Control:
    """A control model's DYR numbers."""

    values: dict[str, float]
    where: str = ""

    NAMES: ClassVar[tuple[str, ...]] = ()
    MODEL: ClassVar[str] = ""
    KIND: ClassVar[str] = ""  # "exciter", "governor" or "stabiliser"
    N_STATES: ClassVar[int] = 0
    FIRST: ClassVar[int] = 0  # where the numbers start in the record (after ICONs)

    @classmethod
    def from_dyr(cls, params: tuple[float, ...], where: str = "") -> Control:
        values = _check(where, cls.MODEL, cls.NAMES, params[cls.FIRST:])
        cls.validate(values, where)
        return cls(values, where)

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        pass

    def vector(self) -> list[float]:
        return [self.values[n] for n in self.NAMES]


@dataclass(frozen=True)
class SEXS(Control):
    MODEL: ClassVar[str] = "SEXS"
    KIND: ClassVar[str] = "exciter"
    NAMES: ClassVar[tuple[str, ...]] = ("TA/TB", "TB", "K", "TE", "EMIN", "EMAX")
    N_STATES: ClassVar[int] = 2

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _positive(where, cls.MODEL, v, "TB")
        if v["TE"] < 0.0:
            raise ModelError(f"{where}: SEXS field TE must be >= 0 (0 bypasses the lag), got {v['TE']}")
        if v["K"] == 0.0:
            raise ModelError(f"{where}: SEXS field K must not be 0")
        _ordered(where, cls.MODEL, v, "EMIN", "EMAX")

    def init(self, efd: float, vt: float) -> tuple[np.ndarray, np.ndarray]:
        """States and packed parameters (with Vref) holding ``efd`` at terminal voltage ``vt``."""
        v = self.values
        if not v["EMIN"] <= efd <= v["EMAX"]:
            raise ModelError(f"{self.where}: SEXS cannot hold the initial Efd = {efd:.4f} within "
                             f"EMIN..EMAX = {v['EMIN']}..{v['EMAX']}")
        u = efd / v["K"]  # the lead-lag's steady output equals its input
        return np.array([u, efd]), np.array(self.vector() + [vt + u])


@dataclass(frozen=True)
class TGOV1(Control):
    MODEL: ClassVar[str] = "TGOV1"
    KIND: ClassVar[str] = "governor"
    NAMES: ClassVar[tuple[str, ...]] = ("R", "T1", "VMAX", "VMIN", "T2", "T3", "Dt")
    N_STATES: ClassVar[int] = 2

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _positive(where, cls.MODEL, v, "R", "T1", "T3")
        _ordered(where, cls.MODEL, v, "VMIN", "VMAX")

    def init(self, pm: float) -> tuple[np.ndarray, np.ndarray]:
        v = self.values
        if not v["VMIN"] <= pm <= v["VMAX"]:
            raise ModelError(f"{self.where}: TGOV1 cannot hold the initial Pm = {pm:.4f} within "
                             f"VMIN..VMAX = {v['VMIN']}..{v['VMAX']}")
        return np.array([pm, pm]), np.array(self.vector() + [pm * v["R"]])


@dataclass(frozen=True)
class IEEEST(Control):
    MODEL: ClassVar[str] = "IEEEST"
    KIND: ClassVar[str] = "stabiliser"
    NAMES: ClassVar[tuple[str, ...]] = ("A1", "A2", "A3", "A4", "A5", "A6", "T1", "T2", "T3", "T4", "T5", "T6", "KS",
                                        "LSMAX", "LSMIN", "VCU", "VCL")
    N_STATES: ClassVar[int] = 7
    FIRST: ClassVar[int] = 2  # ICS (input code), IB (remote bus)

    @classmethod
    def from_dyr(cls, params: tuple[float, ...], where: str = "") -> Control:
        if len(params) >= 2 and int(params[0]) != 1:
            raise ModelError(f"{where}: IEEEST input code ICS = {int(params[0])} is not modelled (1, rotor speed "
                             "deviation, is)")
        return super().from_dyr(params, where)

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _bypassable(where, cls.MODEL, v, "A1", "A2", "A3", "A4", "A5", "A6", "T1", "T2", "T3", "T4", "T5", "T6")
        # PSS/E bypasses a block whose denominator time constants are zero; a numerator above
        # its denominator's order would be a pure derivative, which no record may ask for.
        if (v["A2"] == 0.0 and v["A6"] != 0.0) or (v["A1"] == 0.0 and v["A2"] == 0.0 and v["A5"] != 0.0):
            raise ModelError(f"{where}: IEEEST filter numerator (A5 = {v['A5']}, A6 = {v['A6']}) is of higher "
                             f"order than its denominator (A1 = {v['A1']}, A2 = {v['A2']})")
        _proper(where, cls.MODEL, v, "T1", "T2")
        _proper(where, cls.MODEL, v, "T3", "T4")
        _positive(where, cls.MODEL, v, "T6")
        _ordered(where, cls.MODEL, v, "LSMIN", "LSMAX")

    def init(self) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(self.N_STATES), np.array(self.vector())


@dataclass(frozen=True)
class ESAC1A(Control):
    MODEL: ClassVar[str] = "ESAC1A"
    KIND: ClassVar[str] = "exciter"
    NAMES: ClassVar[tuple[str, ...]] = ("TR", "TB", "TC", "KA", "TA", "VAMAX", "VAMIN", "TE", "KF", "TF", "KC", "KD",
                                        "KE", "E1", "SE(E1)", "E2", "SE(E2)", "VRMAX", "VRMIN")
    N_STATES: ClassVar[int] = 5

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _positive(where, cls.MODEL, v, "TE", "KA")
        _bypassable(where, cls.MODEL, v, "TR", "TB", "TC", "TA", "TF", "KC", "KD")
        _proper(where, cls.MODEL, v, "TC", "TB")
        _filtered(where, cls.MODEL, v, "KF", "TF")
        _ordered(where, cls.MODEL, v, "VAMIN", "VAMAX")
        _ordered(where, cls.MODEL, v, "VRMIN", "VRMAX")
        exciter_saturation(v, where, cls.MODEL)

    def init(self, efd: float, vt: float, ifd: float) -> tuple[np.ndarray, np.ndarray]:
        v = self.values
        a, b = exciter_saturation(v, self.where, self.MODEL)
        ve = efd
        for _ in range(100):  # Efd = VE FEX(KC Ifd / VE): a fixed point, FEX in (0, 1]
            fex = rectifier(v["KC"] * ifd / ve)
            nxt = efd / fex if fex > 0 else ve
            if abs(nxt - ve) < 1e-14:
                break
            ve = nxt
        vfe = v["KD"] * ifd + v["KE"] * ve + saturation(ve, a, b) * ve
        if not (v["VRMIN"] <= vfe <= v["VRMAX"] and v["VAMIN"] <= vfe <= v["VAMAX"]):
            raise ModelError(f"{self.where}: ESAC1A cannot hold the initial Efd = {efd:.4f} (VR = {vfe:.4f} outside "
                             "its limits)")
        u = vfe / v["KA"]
        return np.array([vt, u, vfe, ve, vfe]), np.array(self.vector() + [a, b, vt + u])


@dataclass(frozen=True)
class EXST1(Control):
    MODEL: ClassVar[str] = "EXST1"
    KIND: ClassVar[str] = "exciter"
    NAMES: ClassVar[tuple[str, ...]] = ("TR", "VIMAX", "VIMIN", "TC", "TB", "KA", "TA", "VRMAX", "VRMIN", "KC", "KF",
                                        "TF")
    N_STATES: ClassVar[int] = 4

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _positive(where, cls.MODEL, v, "KA")
        _bypassable(where, cls.MODEL, v, "TR", "TB", "TC", "TA", "TF", "KC")
        _proper(where, cls.MODEL, v, "TC", "TB")
        _filtered(where, cls.MODEL, v, "KF", "TF")
        _ordered(where, cls.MODEL, v, "VIMIN", "VIMAX")
        _ordered(where, cls.MODEL, v, "VRMIN", "VRMAX")

    def init(self, efd: float, vt: float, ifd: float) -> tuple[np.ndarray, np.ndarray]:
        v = self.values
        if not vt * v["VRMIN"] <= efd <= vt * v["VRMAX"] - v["KC"] * ifd:
            raise ModelError(f"{self.where}: EXST1 cannot hold the initial Efd = {efd:.4f} within its output limits")
        u = efd / v["KA"]
        return np.array([vt, u, efd, efd]), np.array(self.vector() + [vt + u])


@dataclass(frozen=True)
class ESST1A(Control):
    MODEL: ClassVar[str] = "ESST1A"
    KIND: ClassVar[str] = "exciter"
    NAMES: ClassVar[tuple[str, ...]] = ("TR", "VIMAX", "VIMIN", "TC", "TB", "TC1", "TB1", "KA", "TA", "VAMAX", "VAMIN",
                                        "VRMAX", "VRMIN", "KC", "KF", "TF", "KLR", "ILR")
    N_STATES: ClassVar[int] = 5
    FIRST: ClassVar[int] = 2  # UEL (input location; 1 = no UEL modelled), VOS (stabiliser location)

    @classmethod
    def from_dyr(cls, params: tuple[float, ...], where: str = "") -> Control:
        if len(params) >= 2 and (int(params[1]) not in (1, 2) or int(params[0]) != 1):
            raise ModelError(f"{where}: ESST1A with UEL = {int(params[0])}, VOS = {int(params[1])} is not modelled "
                             "(UEL = 1, no under-excitation limiter; VOS = 1 or 2)")
        values = _check(where, cls.MODEL, cls.NAMES, params[cls.FIRST:])
        cls.validate(values, where)
        return cls({**values, "VOS": float(int(params[1]))}, where)

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _positive(where, cls.MODEL, v, "KA", "TA")
        _bypassable(where, cls.MODEL, v, "TR", "TB", "TC", "TB1", "TC1", "TF", "KC", "KLR")
        _proper(where, cls.MODEL, v, "TC", "TB")
        _proper(where, cls.MODEL, v, "TC1", "TB1")
        _filtered(where, cls.MODEL, v, "KF", "TF")
        for lo, hi in (("VIMIN", "VIMAX"), ("VAMIN", "VAMAX"), ("VRMIN", "VRMAX")):
            _ordered(where, cls.MODEL, v, lo, hi)

    def init(self, efd: float, vt: float, ifd: float) -> tuple[np.ndarray, np.ndarray]:
        v = self.values
        va = efd + max(v["KLR"] * (ifd - v["ILR"]), 0.0)
        if not (v["VAMIN"] <= va <= v["VAMAX"] and vt * v["VRMIN"] <= efd <= vt * v["VRMAX"] - v["KC"] * ifd):
            raise ModelError(f"{self.where}: ESST1A cannot hold the initial Efd = {efd:.4f} within its limits "
                             f"(VA = {va:.4f}, VAMIN..VAMAX = {v['VAMIN']}..{v['VAMAX']})")
        u = va / v["KA"]
        return np.array([vt, u, u, va, efd]), np.array(self.vector() + [v["VOS"], vt + u])


@dataclass(frozen=True)
class DC4B(Control):
    MODEL: ClassVar[str] = "DC4B"
    KIND: ClassVar[str] = "exciter"
    NAMES: ClassVar[tuple[str, ...]] = ("TR", "KP", "KI", "KD", "TD", "VRMAX", "VRMIN", "KA", "TA", "KE", "TE", "KF",
                                        "TF", "VEMIN", "E1", "SE(E1)", "E2", "SE(E2)")
    N_STATES: ClassVar[int] = 6
    FIRST: ClassVar[int] = 2  # the OEL and UEL input flags (no limiter is modelled)

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _positive(where, cls.MODEL, v, "TE", "KA")
        _bypassable(where, cls.MODEL, v, "TR", "TD", "TA", "TF", "KI", "KD", "KF")
        _filtered(where, cls.MODEL, v, "KD", "TD", "derivative gain")
        _filtered(where, cls.MODEL, v, "KF", "TF")
        _ordered(where, cls.MODEL, v, "VRMIN", "VRMAX")
        exciter_saturation(v, where, cls.MODEL)

    def init(self, efd: float, vt: float) -> tuple[np.ndarray, np.ndarray]:
        v = self.values
        a, b = exciter_saturation(v, self.where, self.MODEL)
        vr = (v["KE"] + saturation(efd, a, b)) * efd
        if not (v["VRMIN"] <= vr <= v["VRMAX"] and efd >= v["VEMIN"]):
            raise ModelError(f"{self.where}: DC4B cannot hold the initial Efd = {efd:.4f} (VR = {vr:.4f}, "
                             f"VRMIN..VRMAX = {v['VRMIN']}..{v['VRMAX']})")
        if v["KI"] == 0.0 and vr != 0.0:
            raise ModelError(f"{self.where}: DC4B without an integrator (KI = 0) holds no steady Efd = {efd:.4f} "
                             "at zero error")
        return np.array([vt, vr / v["KA"], 0.0, vr, efd, efd]), np.array(self.vector() + [a, b, vt])


@dataclass(frozen=True)
class IEEET1(Control):
    MODEL: ClassVar[str] = "IEEET1"
    KIND: ClassVar[str] = "exciter"
    NAMES: ClassVar[tuple[str, ...]] = ("TR", "KA", "TA", "VRMAX", "VRMIN", "KE", "TE", "KF", "TF", "SWITCH", "E1",
                                        "SE(E1)", "E2", "SE(E2)")
    N_STATES: ClassVar[int] = 4

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _positive(where, cls.MODEL, v, "KA", "TE")
        _bypassable(where, cls.MODEL, v, "TR", "TA", "TF", "KF")
        _filtered(where, cls.MODEL, v, "KF", "TF")
        if v["KE"] == 0.0:
            raise ModelError(f"{where}: IEEET1 field KE = 0 asks PSS/E to compute KE at initialisation, which is not "
                             "modelled: give KE")
        _ordered(where, cls.MODEL, v, "VRMIN", "VRMAX")
        exciter_saturation(v, where, cls.MODEL)

    def init(self, efd: float, vt: float) -> tuple[np.ndarray, np.ndarray]:
        v = self.values
        a, b = exciter_saturation(v, self.where, self.MODEL)
        vr = (v["KE"] + saturation(efd, a, b)) * efd
        if not v["VRMIN"] <= vr <= v["VRMAX"]:
            raise ModelError(f"{self.where}: IEEET1 cannot hold the initial Efd = {efd:.4f} (VR = {vr:.4f}, "
                             f"VRMIN..VRMAX = {v['VRMIN']}..{v['VRMAX']})")
        return np.array([vt, vr, efd, efd]), np.array(self.vector() + [a, b, vt + vr / v["KA"]])


@dataclass(frozen=True)
class IEEEG1(Control):
    MODEL: ClassVar[str] = "IEEEG1"
    KIND: ClassVar[str] = "governor"
    NAMES: ClassVar[tuple[str, ...]] = ("K", "T1", "T2", "T3", "UO", "UC", "PMAX", "PMIN", "T4", "K1", "K2", "T5", "K3",
                                        "K4", "T6", "K5", "K6", "T7", "K7", "K8")
    N_STATES: ClassVar[int] = 6
    FIRST: ClassVar[int] = 2  # IBUS2 (a low-pressure machine's bus) and its id

    @classmethod
    def from_dyr(cls, params: tuple[float, ...], where: str = "") -> Control:
        if len(params) >= 2 and int(params[0]) != 0:
            raise ModelError(f"{where}: IEEEG1 drives a second machine (IBUS2 = {int(params[0])}), which is not "
                             "modelled: its low-pressure shaft (K2, K4, K6, K8) is")
        return super().from_dyr(params, where)

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _positive(where, cls.MODEL, v, "T3")
        _bypassable(where, cls.MODEL, v, "T1", "T2", "T4", "T5", "T6", "T7")
        _proper(where, cls.MODEL, v, "T2", "T1")
        if v["K2"] or v["K4"] or v["K6"] or v["K8"]:
            raise ModelError(f"{where}: IEEEG1 low-pressure fractions K2, K4, K6, K8 need a second machine, which is "
                             "not modelled")
        _ordered(where, cls.MODEL, v, "UC", "UO")
        _ordered(where, cls.MODEL, v, "PMIN", "PMAX")

    def init(self, pm: float) -> tuple[np.ndarray, np.ndarray]:
        v = self.values
        share = v["K1"] + v["K3"] + v["K5"] + v["K7"]
        if not share > 0.0:
            raise ModelError(f"{self.where}: IEEEG1 high-pressure fractions K1 + K3 + K5 + K7 must be > 0")
        valve = pm / share
        if not v["PMIN"] <= valve <= v["PMAX"]:
            raise ModelError(f"{self.where}: IEEEG1 cannot hold the initial Pm = {pm:.4f}: its valve {valve:.4f} is "
                             f"outside PMIN..PMAX = {v['PMIN']}..{v['PMAX']}")
        return np.array([0.0, valve, valve, valve, valve, valve]), np.array(self.vector() + [valve])


@dataclass(frozen=True)
class IEESGO(Control):
    MODEL: ClassVar[str] = "IEESGO"
    KIND: ClassVar[str] = "governor"
    NAMES: ClassVar[tuple[str, ...]] = ("T1", "T2", "T3", "T4", "T5", "T6", "K1", "K2", "K3", "PMAX", "PMIN")
    N_STATES: ClassVar[int] = 5

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _bypassable(where, cls.MODEL, v, "T1", "T2", "T3", "T4", "T5", "T6")
        _proper(where, cls.MODEL, v, "T2", "T3")
        _ordered(where, cls.MODEL, v, "PMIN", "PMAX")

    def init(self, pm: float) -> tuple[np.ndarray, np.ndarray]:
        v = self.values
        gain = (1.0 - v["K2"]) + (1.0 - v["K3"]) * v["K2"] + v["K2"] * v["K3"]  # Pm per unit of valve
        valve = pm / gain
        if not v["PMIN"] <= valve <= v["PMAX"]:
            raise ModelError(f"{self.where}: IEESGO cannot hold the initial Pm = {pm:.4f}: its valve {valve:.4f} is "
                             f"outside PMIN..PMAX = {v['PMIN']}..{v['PMAX']}")
        return (np.array([0.0, 0.0, valve, v["K2"] * valve, v["K3"] * v["K2"] * valve]),
                np.array(self.vector() + [valve]))


@dataclass(frozen=True)
class GAST(Control):
    MODEL: ClassVar[str] = "GAST"
    KIND: ClassVar[str] = "governor"
    NAMES: ClassVar[tuple[str, ...]] = ("R", "T1", "T2", "T3", "AT", "KT", "VMAX", "VMIN", "Dt")
    N_STATES: ClassVar[int] = 3

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _positive(where, cls.MODEL, v, "R", "T1", "T2", "T3")
        _ordered(where, cls.MODEL, v, "VMIN", "VMAX")

    def init(self, pm: float) -> tuple[np.ndarray, np.ndarray]:
        v = self.values
        if not (v["VMIN"] <= pm <= v["VMAX"] and pm <= v["AT"] + v["KT"] * (v["AT"] - pm)):
            raise ModelError(f"{self.where}: GAST cannot hold the initial Pm = {pm:.4f} within VMIN..VMAX = "
                             f"{v['VMIN']}..{v['VMAX']} under its load limit AT = {v['AT']}")
        return np.array([pm, pm, pm]), np.array(self.vector() + [pm * v["R"]])


@dataclass(frozen=True)
class HYGOV(Control):
    MODEL: ClassVar[str] = "HYGOV"
    KIND: ClassVar[str] = "governor"
    NAMES: ClassVar[tuple[str, ...]] = ("R", "r", "Tr", "Tf", "Tg", "VELM", "GMAX", "GMIN", "TW", "At", "Dturb", "qNL")
    N_STATES: ClassVar[int] = 4

    @classmethod
    def validate(cls, v: dict[str, float], where: str) -> None:
        _positive(where, cls.MODEL, v, "r", "Tr", "Tf", "Tg", "VELM", "TW", "At")
        if v["R"] < 0.0:
            raise ModelError(f"{where}: HYGOV field R must be >= 0, got {v['R']}")
        _ordered(where, cls.MODEL, v, "GMIN", "GMAX")

    def init(self, pm: float) -> tuple[np.ndarray, np.ndarray]:
        v = self.values
        q = pm / v["At"] + v["qNL"]
        if not (v["GMIN"] <= q <= v["GMAX"] and q > 0.0):
            raise ModelError(f"{self.where}: HYGOV cannot hold the initial Pm = {pm:.4f}: its gate {q:.4f} is "
                             f"outside GMIN..GMAX = {v['GMIN']}..{v['GMAX']}")
        return np.array([0.0, q, q, q]), np.array(self.vector() + [v["R"] * q])


MACHINES: dict[str, type[Machine]] = {m.MODEL: m for m in (GENCLS, GENROU, GENROE, GENSAL)}
CONTROLS: dict[str, type[Control]] = {c.MODEL: c for c in (SEXS, ESAC1A, EXST1, ESST1A, DC4B, IEEET1, TGOV1, IEEEG1,
                                                            IEESGO, GAST, HYGOV, IEEEST)}


# -- one unit's equilibrium ------------------------------------------------------------------------
def _dq(z: complex, delta: float) -> tuple[float, float]:
    """A network-frame phasor in the machine's dq frame (d the real axis, delta - pi/2 behind)."""
    w = z * np.exp(-1j * (delta - math.pi / 2))
    return float(w.real), float(w.imag)


_SOURCES = {"GENROU": genrou_source, "GENROE": genrou_source, "GENSAL": gensal_source}
_MACHINE_DERIVATIVES = {"GENROU": genrou_derivatives, "GENROE": genrou_derivatives, "GENSAL": gensal_derivatives}
_FIELDS = {"GENROU": genrou_field, "GENROE": genrou_field, "GENSAL": gensal_field}


def init_machine(machine: Machine, r: float, vt: complex, i: complex, wb: float
                 ) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A machine's equilibrium at terminal voltage ``vt`` and current ``i`` (machine base):
    (states [delta, omega, ...], packed parameters, Efd, Pm).

    Raises:
        ModelError: no steady state at these terminal conditions.
    """
    from scipy.optimize import fsolve

    if isinstance(machine, GENCLS):
        e = vt + (r + 1j * machine.xpp) * i
        return (np.array([float(np.angle(e)), 1.0]), machine.pack(abs(e)), 0.0,
                float((e * np.conj(i)).real))
    p = machine.pack(r)
    v = machine.values
    source, deriv = _SOURCES[machine.MODEL], _MACHINE_DERIVATIVES[machine.MODEL]
    nx = len(machine.STATES)

    def residual(y: np.ndarray) -> np.ndarray:
        delta, efd = y[0], y[-1]
        x = np.concatenate([[delta, 1.0], y[1:-1]])
        id_, iq = _dq(i, delta)
        vd, vq = _dq(vt, delta)
        ed, eq = source(x, p)
        dx = np.zeros(nx)
        deriv(x, p, id_, iq, efd, 0.0, wb, SWING_PSSE, dx)
        stator = complex(ed, eq) - complex(vd, vq) - (r + 1j * machine.xpp) * complex(id_, iq)  # V = E'' - Z I
        return np.concatenate([[stator.real, stator.imag], dx[2:]])

    # the start: the unsaturated steady state (E'q from the d-axis current, the fluxes from it)
    delta0 = float(np.angle(vt + (r + 1j * v["Xq"]) * i))
    id0, iq0 = _dq(i, delta0)
    vd0, vq0 = _dq(vt, delta0)
    eq0 = vq0 + r * iq0 + v["X'd"] * id0
    efd0 = vq0 + r * iq0 + v["Xd"] * id0
    if isinstance(machine, GENROU):  # and GENROE
        ed0 = vd0 + r * id0 - v["X'q"] * iq0
        y0 = np.array([delta0, eq0, ed0, eq0 - (v["X'd"] - v["Xl"]) * id0, ed0 + (v["X'q"] - v["Xl"]) * iq0, efd0])
    else:
        y0 = np.array([delta0, eq0, eq0 - (v["X'd"] - v["Xl"]) * id0, -(v["Xq"] - v["X''d"]) * iq0, efd0])
    y, _, ok, msg = fsolve(residual, y0, full_output=True, xtol=1e-13)
    if ok != 1 or np.max(np.abs(residual(y))) > 1e-9:
        raise ModelError(f"{machine.where}: no steady state at the power flow's terminal conditions ({msg})")
    x = np.concatenate([[y[0], 1.0], y[1:-1]])
    id_, iq = _dq(i, y[0])
    dx = np.zeros(nx)
    te = deriv(x, p, id_, iq, y[-1], 0.0, wb, SWING_PSSE, dx)
    return x, p, float(y[-1]), float(te)


def field_of(machine: Machine, x: np.ndarray, p: np.ndarray, id_: float) -> float:
    """Xad·Ifd at states ``x`` and d-axis current ``id_`` (machine base); 0 for GENCLS."""
    if isinstance(machine, GENCLS):
        return 0.0
    return float(_FIELDS[machine.MODEL](x, p, id_))


def source_of(machine: Machine, x: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """The machine's source ed + j eq in its dq frame at states ``x``."""
    if isinstance(machine, GENCLS):
        return 0.0, float(p[2])
    return _SOURCES[machine.MODEL](x, p)


def field_current(machine: Machine, x: np.ndarray, p: np.ndarray, i: complex) -> float:
    """Xad·Ifd at states ``x`` and current ``i`` (machine base, network frame); 0 for GENCLS."""
    return field_of(machine, x, p, _dq(i, x[0])[0])


def init_controls(machine: Machine, x: np.ndarray, p: np.ndarray, i: complex, vt: float, efd: float, pm: float,
                  exciter: Control | None, governor: Control | None, stabiliser: Control | None
                  ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each control's (states, packed parameters) holding ``efd`` and ``pm`` at ``vt``."""
    out = {}
    if exciter is not None:
        if isinstance(exciter, (ESAC1A, EXST1, ESST1A)):
            out["exciter"] = exciter.init(efd, vt, field_current(machine, x, p, i))
        else:
            out["exciter"] = exciter.init(efd, vt)
    if governor is not None:
        out["governor"] = governor.init(pm)
    if stabiliser is not None:
        out["stabiliser"] = stabiliser.init()
    return out


# -- the batched engine's detailed machines ---------------------------------------------------------
#: Model codes in the packed parameters (0: none; a machine's 0 is GENCLS).
MACHINE_CODES = {"GENCLS": 0, "GENROU": 1, "GENROE": 1, "GENSAL": 2}
EXCITER_CODES = {"SEXS": 1, "ESAC1A": 2, "EXST1": 3, "ESST1A": 4, "DC4B": 5, "IEEET1": 6}
GOVERNOR_CODES = {"TGOV1": 1, "HYGOV": 2, "IEEEG1": 3, "IEESGO": 4, "GAST": 5}
STABILISER_CODES = {"IEEEST": 1}
#: The engine's packed SG parameters with detailed machines: the classical rows (M, D, E, Pm:
#: :data:`gfm_env.devices.SG_ROWS`), then these rows, then each model's vector at its offset.
(D_OFFSET, D_MACHINE, D_EXCITER, D_GOVERNOR, D_STABILISER, D_RATIO, D_R, D_X, D_EFD0, D_PM0,
 D_SWING) = range(4, 15)
P_MACHINE, N_P_MACHINE = 15, 23
P_EXCITER, N_P_EXCITER = P_MACHINE + N_P_MACHINE, 22
P_GOVERNOR, N_P_GOVERNOR = P_EXCITER + N_P_EXCITER, 21
P_STABILISER, N_P_STABILISER = P_GOVERNOR + N_P_GOVERNOR, 17
N_DETAILED_ROWS = P_STABILISER + N_P_STABILISER
#: The extra states of one machine (after the engine's delta and speed deviation): the
#: machine's, its exciter's, its governor's and its stabiliser's, each block at its maximum size.
X_MACHINE, N_X_MACHINE = 0, 4
X_EXCITER, N_X_EXCITER = 4, 6
X_GOVERNOR, N_X_GOVERNOR = 10, 6
X_STABILISER, N_X_STABILISER = 16, 7
N_EXTRA = 23


@njit(cache=True)
def _unit_state(x: np.ndarray, sgp: np.ndarray, i: int, ns: int, xm: np.ndarray) -> int:
    """Gather machine ``i``'s [delta, omega, machine states] into ``xm``; returns its block's offset."""
    off = int(sgp[D_OFFSET, i])
    xm[0] = x[i]
    xm[1] = 1.0 + x[ns + i]
    for k in range(N_X_MACHINE):
        xm[2 + k] = x[off + X_MACHINE + k]
    return off


@njit(cache=True)
def _unit_source(xm: np.ndarray, sgp: np.ndarray, i: int) -> tuple[float, float]:
    code = sgp[D_MACHINE, i]
    p = sgp[P_MACHINE:P_MACHINE + N_P_MACHINE, i]
    if code == 1.0:
        return genrou_source(xm, p)
    if code == 2.0:
        return gensal_source(xm, p)
    return 0.0, p[2]


@njit(cache=True)
def detailed_emfs(x: np.ndarray, sgp: np.ndarray, Er: np.ndarray, Ei: np.ndarray) -> None:
    """Each machine's source (its sub-transient EMF; GENCLS's EMF) in the network frame into
    ``Er[:ns]``, ``Ei[:ns]`` [pu]."""
    ns = sgp.shape[1]
    xm = np.empty(2 + N_X_MACHINE)
    for i in range(ns):
        _unit_state(x, sgp, i, ns, xm)
        ed, eq = _unit_source(xm, sgp, i)
        c, s = math.cos(xm[0] - 0.5 * math.pi), math.sin(xm[0] - 0.5 * math.pi)
        Er[i] = c * ed - s * eq
        Ei[i] = s * ed + c * eq


@njit(cache=True)
def detailed_derivatives(x: np.ndarray, sgp: np.ndarray, Er: np.ndarray, Ei: np.ndarray, Ir: np.ndarray,
                         Ii: np.ndarray, wb: float, dx: np.ndarray) -> None:
    """:func:`machine_derivatives` without its outputs (the engine's call)."""
    machine_derivatives(x, sgp, Er, Ei, Ir, Ii, wb, dx, np.empty((0, 2)))


@njit(cache=True)
def machine_derivatives(x: np.ndarray, sgp: np.ndarray, Er: np.ndarray, Ei: np.ndarray, Ir: np.ndarray,
                        Ii: np.ndarray, wb: float, dx: np.ndarray, out: np.ndarray) -> None:
    """dx/dt of every machine and its controls given the sources' voltages and currents
    [pu, system base], and (if ``out`` has rows) each machine's Efd and Pm into ``out[i]``
    (machine base): the machine's delta and speed deviation into ``dx[i]``, ``dx[ns + i]``,
    the rest into its block."""
    ns = sgp.shape[1]
    xm = np.empty(2 + N_X_MACHINE)
    dxm = np.zeros(2 + N_X_MACHINE)
    for i in range(ns):
        off = _unit_state(x, sgp, i, ns, xm)
        ratio, r, xs = sgp[D_RATIO, i], sgp[D_R, i], sgp[D_X, i]
        ir, ii = Ir[i] / ratio, Ii[i] / ratio  # machine base
        c, s = math.cos(xm[0] - 0.5 * math.pi), math.sin(xm[0] - 0.5 * math.pi)
        id_, iq = c * ir + s * ii, -s * ir + c * ii
        vr, vi = Er[i] - (r * ir - xs * ii), Ei[i] - (r * ii + xs * ir)  # V = E - (R + jX) I
        vt = math.sqrt(vr * vr + vi * vi)
        pm_code, ex_code, gov_code, st_code = sgp[D_MACHINE, i], sgp[D_EXCITER, i], sgp[D_GOVERNOR, i], \
            sgp[D_STABILISER, i]
        pmach = sgp[P_MACHINE:P_MACHINE + N_P_MACHINE, i]
        vs = 0.0
        if st_code == 1.0:
            vs = ieeest_derivatives(x[off + X_STABILISER:off + X_STABILISER + N_X_STABILISER],
                                    sgp[P_STABILISER:P_STABILISER + N_P_STABILISER, i], xm[1] - 1.0, vt,
                                    dx[off + X_STABILISER:off + X_STABILISER + N_X_STABILISER])
        else:
            for k in range(N_X_STABILISER):
                dx[off + X_STABILISER + k] = 0.0
        efd = sgp[D_EFD0, i]
        xe = x[off + X_EXCITER:off + X_EXCITER + N_X_EXCITER]
        dxe = dx[off + X_EXCITER:off + X_EXCITER + N_X_EXCITER]
        for k in range(N_X_EXCITER):
            dxe[k] = 0.0
        pe = sgp[P_EXCITER:P_EXCITER + N_P_EXCITER, i]
        if ex_code == 1.0:
            efd = sexs_derivatives(xe, pe, vt, vs, dxe)
        elif ex_code == 5.0:
            efd = dc4b_derivatives(xe, pe, vt, vs, dxe)
        elif ex_code == 6.0:
            efd = ieeet1_derivatives(xe, pe, vt, vs, dxe)
        elif ex_code > 0.0:
            ifd = 0.0
            if pm_code == 1.0:
                ifd = genrou_field(xm, pmach, id_)
            elif pm_code == 2.0:
                ifd = gensal_field(xm, pmach, id_)
            if ex_code == 2.0:
                efd = esac1a_derivatives(xe, pe, vt, vs, ifd, dxe)
            elif ex_code == 3.0:
                efd = exst1_derivatives(xe, pe, vt, vs, ifd, dxe)
            else:
                efd = esst1a_derivatives(xe, pe, vt, vs, ifd, dxe)
        pm = sgp[D_PM0, i]
        xg = x[off + X_GOVERNOR:off + X_GOVERNOR + N_X_GOVERNOR]
        dxg = dx[off + X_GOVERNOR:off + X_GOVERNOR + N_X_GOVERNOR]
        for k in range(N_X_GOVERNOR):
            dxg[k] = 0.0
        pg = sgp[P_GOVERNOR:P_GOVERNOR + N_P_GOVERNOR, i]
        if gov_code == 1.0:
            pm = tgov1_derivatives(xg, pg, xm[1], dxg)
        elif gov_code == 2.0:
            pm = hygov_derivatives(xg, pg, xm[1], dxg)
        elif gov_code == 3.0:
            pm = ieeeg1_derivatives(xg, pg, xm[1], dxg)
        elif gov_code == 4.0:
            pm = ieesgo_derivatives(xg, pg, xm[1], dxg)
        elif gov_code == 5.0:
            pm = gast_derivatives(xg, pg, xm[1], dxg)
        for k in range(2 + N_X_MACHINE):
            dxm[k] = 0.0
        if pm_code == 1.0:
            genrou_derivatives(xm, pmach, id_, iq, efd, pm, wb, sgp[D_SWING, i], dxm)
        elif pm_code == 2.0:
            gensal_derivatives(xm, pmach, id_, iq, efd, pm, wb, sgp[D_SWING, i], dxm)
        else:
            gencls_derivatives(xm, pmach, id_, iq, efd, pm, wb, sgp[D_SWING, i], dxm)
        dx[i] = dxm[0]
        dx[ns + i] = dxm[1]
        if out.shape[0] > 0:
            out[i, 0], out[i, 1] = efd, pm
        for k in range(N_X_MACHINE):
            dx[off + X_MACHINE + k] = dxm[2 + k]


def unit_models(records: list, bus: int, id_: str) -> tuple[Machine, dict[str, Control], list]:
    """One generator's models from its DYR records: the machine (its first machine record),
    its controls by kind (``"exciter"``, ``"governor"``, ``"stabiliser"``), and the records no
    model here takes (the caller says what it does with them).

    Raises:
        ModelError: no machine record, a record whose numbers its model cannot take, or two
            controls of one kind.
    """
    mrec = next((r for r in records if r.model in MACHINES), None)
    if mrec is None:
        raise ModelError(f"generator at bus {bus} id {id_!r} has no machine record ({' or '.join(MACHINES)}) "
                         "in the DYR")
    machine = MACHINES[mrec.model].from_dyr(mrec.params, mrec.where())
    controls: dict[str, Control] = {}
    unmodelled = []
    for rec in records:
        if rec is mrec:
            continue
        ctrl_cls = CONTROLS.get(rec.model)
        if ctrl_cls is None:
            unmodelled.append(rec)
            continue
        ctrl = ctrl_cls.from_dyr(rec.params, rec.where())
        if ctrl.KIND in controls:
            raise ModelError(f"{rec.where()}: a second {ctrl.KIND} for one machine")
        controls[ctrl.KIND] = ctrl
    return machine, controls, unmodelled


@dataclass(frozen=True, eq=False)
class DetailedGenerators:
    """The grid's machines with their DYR models, for the batched engine: packed parameters
    (:data:`N_DETAILED_ROWS` rows, the classical SG rows first) and the extra states
    (:data:`N_EXTRA` per machine, appended after the GFM blocks at ``offset``).

    Attributes:
        units: (machine, exciter, governor, stabiliser) per machine, in the case's order.
        sgp: Packed parameters (N_DETAILED_ROWS, ns).
        x_sg: The engine's SG states at equilibrium (2, ns): delta, speed deviation.
        x_extra: The extra states (ns * N_EXTRA,).
        unmodelled: The machines' DYR records no model here takes (ignored).
        M, D: 2H and D on the system base (the engine's divergence test and COI read them).
    """

    units: tuple[tuple[Machine, Control | None, Control | None, Control | None], ...]
    sgp: np.ndarray
    x_sg: np.ndarray
    x_extra: np.ndarray
    unmodelled: tuple = ()

    @property
    def n(self) -> int:
        return len(self.units)

    @property
    def M(self) -> np.ndarray:
        return self.sgp[0]

    @classmethod
    def from_records(cls, records, gen_bus: np.ndarray, gen_id: tuple[str, ...] | None, gen_mva: np.ndarray,
                     xd_p: np.ndarray, sbase: float | None, V: np.ndarray, S: np.ndarray, offset: int, wb: float,
                     inertia_scale: float = 1.0, damping_scale: float = 1.0, strict: bool = False,
                     ra: np.ndarray | None = None, swing: float = SWING_PSSE) -> DetailedGenerators:
        """The machines at buses ``gen_bus`` (ids ``gen_id``) from their DYR ``records``, at
        equilibrium with terminal voltages ``V`` and injections ``S`` [pu, system base];
        ``xd_p`` (system base) gives GENCLS its source reactance (the RAW's ZSORCE); ``sbase``
        None infers the system base from a GENROU or GENSAL record's X'd and ``xd_p``; every
        record's H and D are scaled by ``inertia_scale`` and ``damping_scale``; ``ra`` is each
        machine's stator resistance on its base (PSS/E's ZSORCE R; None: 0); ``swing`` the swing
        equation's convention (:func:`shaft`).

        Raises:
            ModelError: a machine without a machine record, a record we cannot take, or one
                we do not model under ``strict``.
        """
        by_unit: dict[tuple[int, str], list] = {}
        for rec in records:
            by_unit.setdefault((rec.bus, rec.id), []).append(rec)
        ns = len(gen_bus)
        if sbase is None:  # the case keeps X'd on the system base: X'd(record) SBASE / MBASE
            sbase = next((gen_mva[k] * xd_p[k] / MACHINES[r.model].from_dyr(r.params).values["X'd"]
                          for k in range(ns) for r in by_unit.get((int(gen_bus[k]), gen_id[k] if gen_id else "1"), [])
                          if r.model in ("GENROU", "GENROE", "GENSAL")), 100.0)
        sgp = np.zeros((N_DETAILED_ROWS, ns))
        x_sg = np.zeros((2, ns))
        x_extra = np.zeros(ns * N_EXTRA)
        units, ignored = [], []
        for k in range(ns):
            key = (int(gen_bus[k]), gen_id[k] if gen_id is not None else "1")
            machine, controls, unmodelled = unit_models(by_unit.get(key, []), *key)
            ignored += unmodelled
            if strict and unmodelled:
                rec = unmodelled[0]
                raise ModelError(f"{rec.where()}: {rec.model} is not modelled (strict)")
            # (without strict the reader has named each unmodelled record once: gfm_env.grid.psse_case)
            if inertia_scale != 1.0 or damping_scale != 1.0:
                scaled = {"H": machine.values["H"] * inertia_scale, "D": machine.values["D"] * damping_scale}
                machine = dataclasses.replace(machine, values={**machine.values, **scaled})
            ratio = gen_mva[k] / sbase
            if isinstance(machine, GENCLS):
                machine = GENCLS(machine.values, machine.where, xsource=float(xd_p[k] * ratio))
            vt = complex(V[k])
            i = complex(np.conj(S[k] / vt)) / ratio  # machine base
            r = float(ra[k]) if ra is not None else 0.0
            xm, pm_vec, efd, pm = init_machine(machine, r, vt, i, wb)
            ctl = init_controls(machine, xm, pm_vec, i, abs(vt), efd, pm, controls.get("exciter"),
                                controls.get("governor"), controls.get("stabiliser"))
            h = machine.values["H"]
            sgp[0, k] = 2.0 * h * ratio
            sgp[1, k] = machine.values["D"] * ratio
            sgp[2, k] = abs(complex(*source_of(machine, xm, pm_vec)))
            sgp[3, k] = pm * ratio
            sgp[D_OFFSET, k] = offset + k * N_EXTRA
            sgp[D_MACHINE, k] = MACHINE_CODES[machine.MODEL]
            sgp[D_RATIO, k] = ratio
            sgp[D_R, k] = r
            sgp[D_X, k] = machine.xpp
            sgp[D_EFD0, k] = efd
            sgp[D_PM0, k] = pm
            sgp[D_SWING, k] = swing
            sgp[P_MACHINE:P_MACHINE + len(pm_vec), k] = pm_vec
            x_sg[:, k] = xm[0], xm[1] - 1.0
            base = k * N_EXTRA
            x_extra[base + X_MACHINE:base + X_MACHINE + len(xm) - 2] = xm[2:]
            for kind, codes, code_row, prow, xrow in (
                    ("exciter", EXCITER_CODES, D_EXCITER, P_EXCITER, X_EXCITER),
                    ("governor", GOVERNOR_CODES, D_GOVERNOR, P_GOVERNOR, X_GOVERNOR),
                    ("stabiliser", STABILISER_CODES, D_STABILISER, P_STABILISER, X_STABILISER)):
                if kind in ctl:
                    xs, ps = ctl[kind]
                    sgp[code_row, k] = codes[controls[kind].MODEL]
                    sgp[prow:prow + len(ps), k] = ps
                    x_extra[base + xrow:base + xrow + len(xs)] = xs
            units.append((machine, controls.get("exciter"), controls.get("governor"), controls.get("stabiliser")))
        return cls(tuple(units), np.ascontiguousarray(sgp), x_sg, x_extra, tuple(ignored))

    def source_reactance(self) -> np.ndarray:
        """Each machine's source impedance R + jX''d on the system base [pu]."""
        return (self.sgp[D_R] + 1j * self.sgp[D_X]) / self.sgp[D_RATIO]

    def pack(self) -> np.ndarray:
        return self.sgp
