"""Devices: classical synchronous generators and REGFM_A1 droop grid-forming inverters.

Each device type is vectorised over all its units. States are arrays of shape
``(B, n_states, n_units)`` (B events in the batch), named as the paper and the WECC
REGFM_A1 specification name them. Each class has three verbs: ``init`` (from the power
flow), ``emf`` (the internal voltage the network sees) and ``derivatives``.

Per-unit conventions: generator quantities on the 100 MVA system base; inverter
controls (mp, mq, limits, Xe, Imax) on the inverter's own MVA base, converted at the
network interface.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from gfm_env.case68 import OMEGA_B


def _check_positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = np.all(np.isfinite(value)) and (np.all(value >= 0) if allow_zero else np.all(value > 0))
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}")


@dataclass(frozen=True)
class REGFMA1Params:
    """REGFM_A1 droop grid-forming inverter parameters (inverter MVA base).

    Defaults: the REGFM_A1 values of the calibration study (``docs/calibration.md``);
    typical values across PowerWorld, PSS/E and PSTess ``gfma.m`` are in brackets where
    they differ. TPf = 0.05 s and Xe = 0.08 follow the design notes' finding that a slower
    P measurement and a stiffer coupling bring the inverter loop's damping down at large mp.

    Attributes:
        mp: P-f droop gain [pu freq / pu power]; one value or one per GFM.
        mq: Q-V droop gain [pu V / pu Q].
        TPf: Active-power measurement filter [s] (typical 0.01).
        TQf: Reactive-power measurement filter [s].
        TVf: Terminal-voltage measurement filter [s].
        Re: Coupling resistance [pu].
        Xe: Coupling reactance [pu] (typical 0.15).
        kpv: Voltage controller proportional gain [pu].
        kiv: Voltage controller integral gain [1/s] (typical 5.86).
        Emax: Internal voltage upper limit [pu].
        Emin: Internal voltage lower limit [pu].
        Pmax: Active power upper limit [pu].
        Pmin: Active power lower limit [pu].
        kppmax: Overload limiter proportional gain [pu freq / pu power].
        kipmax: Overload limiter integral gain [pu freq / (pu power s)].
        Qmax: Reactive power upper limit [pu].
        Qmin: Reactive power lower limit [pu].
        kpqmax: Reactive limiter proportional gain [pu V / pu Q].
        kiqmax: Reactive limiter integral gain [pu V / (pu Q s)].
        Imax: Current limit [pu] (typical 1.5-2.0).
        p_limiter: Pmax/Pmin PI limiters on.
        q_limiter: Qmax/Qmin PI limiters on.
        current_limiter: Imax on (a limited GFM becomes a current source).
    """

    mp: float | tuple[float, ...] = 0.011
    mq: float = 0.05
    TPf: float = 0.05
    TQf: float = 0.01
    TVf: float = 0.01
    Re: float = 0.0
    Xe: float = 0.08
    kpv: float = 0.0
    kiv: float = 10.0
    Emax: float = 1.15
    Emin: float = 0.0
    Pmax: float = 1.0
    Pmin: float = 0.0
    kppmax: float = 0.01
    kipmax: float = 0.1
    Qmax: float = 0.5
    Qmin: float = -0.5
    kpqmax: float = 0.1
    kiqmax: float = 20.0
    Imax: float = 1.2
    p_limiter: bool = True
    q_limiter: bool = True
    current_limiter: bool = True

    def __post_init__(self) -> None:
        _check_positive("mp", np.asarray(self.mp, dtype=float))
        for name in ("TPf", "TQf", "TVf", "Xe", "Imax"):
            _check_positive(name, getattr(self, name))
        for name in ("mq", "Re", "kpv", "kiv", "kppmax", "kipmax", "kpqmax", "kiqmax"):
            _check_positive(name, getattr(self, name), allow_zero=True)
        for lo, hi in (("Pmin", "Pmax"), ("Qmin", "Qmax"), ("Emin", "Emax")):
            if not getattr(self, lo) < getattr(self, hi):
                raise ValueError(f"{lo}={getattr(self, lo)} must be below {hi}={getattr(self, hi)}")

    def unlimited(self, tau: float | None = None) -> REGFMA1Params:
        """The paper's equations (2a)-(2d): limiters off, optionally TPf = TQf = TVf = tau."""
        out = replace(self, p_limiter=False, q_limiter=False, current_limiter=False, Emin=-1e3, Emax=1e3)
        return out if tau is None else replace(out, TPf=tau, TQf=tau, TVf=tau)


@dataclass(frozen=True, eq=False)
class ClassicalGenerator:
    """Classical synchronous generators: E' behind x'd, swing equation (paper eq. 1).

    ``M dΔω/dt = Pm - Pe - D Δω``, ``dδ/dt = ω_b Δω`` with Δω = ω - 1 [pu]; system base.

    Attributes:
        M: Inertia 2H (after scaling) [s].
        D: Damping [pu power / pu speed].
        E: Internal voltage magnitude |E'| [pu].
        Pm: Mechanical power (= initial electrical power) [pu].
    """

    M: np.ndarray
    D: np.ndarray
    E: np.ndarray
    Pm: np.ndarray

    state_names = ("delta", "domega")

    @property
    def n(self) -> int:
        return len(self.M)

    @classmethod
    def init(cls, H: np.ndarray, D: np.ndarray, xd_p: np.ndarray, V: np.ndarray, S: np.ndarray
             ) -> tuple[ClassicalGenerator, np.ndarray]:
        """Units and their equilibrium states from terminal voltage and injection.

        Args:
            H: Inertia constants (already scaled) [s], system base.
            D: Damping [pu], system base.
            xd_p: Transient reactance [pu], system base.
            V: Complex terminal voltages [pu].
            S: Complex power injected at the terminal [pu].

        Returns:
            The device and its states, shape (2, n).
        """
        current = np.conj(S / V)
        E = V + 1j * xd_p * current
        dev = cls(M=2.0 * H, D=np.asarray(D, float), E=np.abs(E), Pm=(E * np.conj(current)).real)
        return dev, np.stack([np.angle(E), np.zeros(len(H))])

    def emf(self, x: np.ndarray) -> np.ndarray:
        """Complex internal voltage, shape (B, n)."""
        return _polar(self.E, x[:, 0])

    def derivatives(self, x: np.ndarray, Pe: np.ndarray, out: np.ndarray) -> None:
        """Write dx/dt into ``out`` (B, 2, n) given electrical power ``Pe`` (B, n) [pu]."""
        dw = x[:, 1]
        out[:, 0] = OMEGA_B * dw
        out[:, 1] = (self.Pm - Pe - self.D * dw) / self.M


# State order of one REGFM_A1 unit.
GFM_STATES = ("delta", "Pf", "Qf", "Vf", "xv", "xpmax", "xpmin", "xqmax", "xqmin")


@dataclass(frozen=True, eq=False)
class REGFMA1:
    """REGFM_A1 droop grid-forming inverters, vectorised over units.

    Voltage source E∠δ behind Re + jXe at the terminal bus (WECC REGFM_A1, PNNL):

    - filters: ``Pf' = (P - Pf)/TPf``, ``Qf' = (Q - Qf)/TQf``, ``Vf' = (|Vt| - Vf)/TVf``;
    - P-f droop: ``Δω = mp (Pset - Pf) + ΔPmax + ΔPmin``, ``δ' = ω_b Δω``, with ΔPmax =
      min(0, kppmax (Pmax - Pf) + xpmax) and ΔPmin = max(0, kppmax (Pmin - Pf) + xpmin),
      PI integrators (kipmax) with anti-windup at 0;
    - Q-V droop: ``Vref = Vset + mq (Qset - Qf) + ΔQmax + ΔQmin`` (kpqmax, kiqmax);
    - voltage PI (Vflag = 1): ``E = kpv (Vref - Vf) + xv``, ``xv' = kiv (Vref - Vf)``,
      E and xv limited to [Emin, Emax] with anti-windup;
    - current limit |I| <= Imax, handled at the network interface
      (:meth:`gfm_env.simulator.System`): a limited unit injects Imax at the angle of its
      unlimited current.

    With the limiters off and TPf = TQf = TVf = τ this is exactly the paper's (2a)-(2d)
    under ``ω = 1 + mp (Pset - Pf)``, ``Ve = Vref - Vf`` (tested).

    Attributes:
        p: Parameters (inverter base).
        S: Rating of each unit [pu of the 100 MVA system base].
        Pset, Qset, Vset: Set-points [pu, inverter base].
    """

    p: REGFMA1Params
    S: np.ndarray
    Pset: np.ndarray
    Qset: np.ndarray
    Vset: np.ndarray
    state_names = GFM_STATES

    @property
    def n(self) -> int:
        return len(self.S)

    @property
    def Z(self) -> np.ndarray:
        """Coupling impedance on the system base [pu]."""
        return (self.p.Re + 1j * self.p.Xe) / self.S

    @property
    def Imax_sys(self) -> np.ndarray:
        """Current limit on the system base [pu]."""
        return self.p.Imax * self.S

    @classmethod
    def init(cls, p: REGFMA1Params, S: np.ndarray, V: np.ndarray, S_inj: np.ndarray
             ) -> tuple[REGFMA1, np.ndarray]:
        """Units and equilibrium states from terminal voltage and injection.

        Args:
            p: Parameters.
            S: Ratings [pu system base].
            V: Complex terminal voltages [pu].
            S_inj: Complex injection at the terminal [pu system base].

        Raises:
            ValueError: A unit starts outside its P, Q, E or current limits.
        """
        current = np.conj(S_inj / V)
        E = V + (p.Re + 1j * p.Xe) / S * current
        P0, Q0 = S_inj.real / S, S_inj.imag / S
        checks = [
            ("Pset", P0, p.Pmin, p.Pmax, p.p_limiter),
            ("Qset", Q0, p.Qmin, p.Qmax, p.q_limiter),
            ("|E|", np.abs(E), p.Emin, p.Emax, True),
            ("|I|", np.abs(current) / S, 0.0, p.Imax, p.current_limiter),
        ]
        for name, value, lo, hi, active in checks:
            if active and (np.any(value < lo) or np.any(value > hi)):
                raise ValueError(
                    f"GFM initial {name} in [{value.min():.4f}, {value.max():.4f}] pu lies outside "
                    f"its limits [{lo}, {hi}]; change the GFM dispatch or the limits"
                )
        dev = cls(p=p, S=np.asarray(S, float), Pset=P0, Qset=Q0, Vset=np.abs(V))
        n = len(S)
        x0 = np.zeros((len(GFM_STATES), n))
        x0[0], x0[1], x0[2], x0[3], x0[4] = np.angle(E), P0, Q0, np.abs(V), np.abs(E)
        return dev, x0

    def _p_droop(self, x: np.ndarray, mp: np.ndarray) -> np.ndarray:
        """Δω [pu] of each unit."""
        p = self.p
        Pf = x[:, 1]
        dw = mp * (self.Pset - Pf)
        if p.p_limiter:
            dw = dw + np.minimum(p.kppmax * (p.Pmax - Pf) + np.minimum(x[:, 5], 0.0), 0.0)
            dw = dw + np.maximum(p.kppmax * (p.Pmin - Pf) + np.maximum(x[:, 6], 0.0), 0.0)
        return dw

    def _vref(self, x: np.ndarray) -> np.ndarray:
        p = self.p
        Qf = x[:, 2]
        vref = self.Vset + p.mq * (self.Qset - Qf)
        if p.q_limiter:
            vref = vref + np.minimum(p.kpqmax * (p.Qmax - Qf) + np.minimum(x[:, 7], 0.0), 0.0)
            vref = vref + np.maximum(p.kpqmax * (p.Qmin - Qf) + np.maximum(x[:, 8], 0.0), 0.0)
        return vref

    def omega(self, x: np.ndarray, mp: np.ndarray) -> np.ndarray:
        """Frequency deviation Δω = ω - 1 of each unit [pu], shape (B, n)."""
        return self._p_droop(x, mp)

    def emf(self, x: np.ndarray) -> np.ndarray:
        """Complex internal voltage E∠δ (system base voltage = inverter base), (B, n)."""
        p = self.p
        E = p.kpv * (self._vref(x) - x[:, 3]) + np.clip(x[:, 4], p.Emin, p.Emax)
        return _polar(np.clip(E, p.Emin, p.Emax), x[:, 0])

    def derivatives(self, x: np.ndarray, P: np.ndarray, Q: np.ndarray, Vt: np.ndarray,
                    mp: np.ndarray, out: np.ndarray) -> None:
        """Write dx/dt into ``out`` (B, 9, n).

        Args:
            x: States (B, 9, n).
            P, Q: Terminal injection [pu, inverter base], (B, n).
            Vt: Terminal voltage magnitude [pu], (B, n).
            mp: Droop gains, broadcastable to (B, n).
            out: Output array (B, 9, n).
        """
        p = self.p
        Pf, Qf, Vf = x[:, 1], x[:, 2], x[:, 3]
        out[:, 0] = OMEGA_B * self._p_droop(x, mp)
        out[:, 1] = (P - Pf) / p.TPf
        out[:, 2] = (Q - Qf) / p.TQf
        out[:, 3] = (Vt - Vf) / p.TVf
        dxv = p.kiv * (self._vref(x) - Vf)
        xv = x[:, 4]
        out[:, 4] = np.where(((xv >= p.Emax) & (dxv > 0)) | ((xv <= p.Emin) & (dxv < 0)), 0.0, dxv)
        _pi_limiter(out, 5, 6, x, p.p_limiter, p.kipmax, p.Pmax - Pf, p.Pmin - Pf)
        _pi_limiter(out, 7, 8, x, p.q_limiter, p.kiqmax, p.Qmax - Qf, p.Qmin - Qf)


def _polar(mag: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """mag∠angle as complex; cos and sin are much cheaper than a complex exp."""
    z = np.empty(np.broadcast_shapes(np.shape(mag), angle.shape), dtype=complex)
    z.real = mag * np.cos(angle)
    z.imag = mag * np.sin(angle)
    return z


def _pi_limiter(out: np.ndarray, i_max: int, i_min: int, x: np.ndarray, on: bool, ki: float,
                err_max: np.ndarray, err_min: np.ndarray) -> None:
    """Integrators of an upper (output <= 0) and lower (output >= 0) PI limiter pair.

    Anti-windup: the upper integrator stops at 0 while its input would push it positive
    (and the lower one likewise below 0), as in PSTess ``gfma.m`` with the windup flag set.
    """
    if not on:
        out[:, i_max] = 0.0
        out[:, i_min] = 0.0
        return
    d_max = ki * err_max
    d_min = ki * err_min
    out[:, i_max] = np.where((x[:, i_max] >= 0.0) & (d_max > 0.0), 0.0, d_max)
    out[:, i_min] = np.where((x[:, i_min] <= 0.0) & (d_min < 0.0), 0.0, d_min)


@dataclass(frozen=True)
class GFMSizing:
    """Where the GFMs sit and how big they are.

    Defaults (calibration study, ``docs/calibration.md``): GFMs rated at their bus's
    load dispatching 30 % of it, the sizing under which the cost optimum moves with
    topology in the paper's order (S1 < S2 < S3, S4 apart).

    Attributes:
        rating_factor: GFM rating as a multiple of its bus's load |S| [-].
        dispatch: Active power set-point as a fraction of the rating [-]
            (headroom to Pmax = ``Pmax - dispatch``).
        rebalance_sg: Scale the SG schedules down by the GFM output so the slack bus does
            not absorb it.
    """

    rating_factor: float = 1.0
    dispatch: float = 0.3
    rebalance_sg: bool = True

    def __post_init__(self) -> None:
        _check_positive("rating_factor", self.rating_factor)
        _check_positive("dispatch", self.dispatch, allow_zero=True)


@dataclass(frozen=True)
class ModelConfig:
    """Everything that defines the dynamic model apart from topology and disturbance.

    Attributes:
        gfm: REGFM_A1 parameters.
        sizing: GFM rating and dispatch.
        inertia_scale: Factor on every SG's H (the paper lowers the inertia) [-].
        damping_scale: Factor on the tabled SG damping D [-].
    """

    gfm: REGFMA1Params = field(default_factory=REGFMA1Params)
    sizing: GFMSizing = field(default_factory=GFMSizing)
    inertia_scale: float = 0.3
    damping_scale: float = 1.0

    def __post_init__(self) -> None:
        _check_positive("inertia_scale", self.inertia_scale)
        _check_positive("damping_scale", self.damping_scale, allow_zero=True)

    def replace(self, **changes: object) -> ModelConfig:
        """A copy with top-level fields or REGFM_A1 fields (by name) changed."""
        gfm_names = {f.name for f in fields(REGFMA1Params)}
        gfm_changes = {k: v for k, v in changes.items() if k in gfm_names}
        top = {k: v for k, v in changes.items() if k not in gfm_names}
        cfg = replace(self, **top)
        return replace(cfg, gfm=replace(cfg.gfm, **gfm_changes)) if gfm_changes else cfg


PRESETS = ("default", "bare", "limited")


def preset(name: str) -> ModelConfig:
    """Named model configurations.

    - ``"default"``: the calibrated configuration (:class:`REGFMA1Params`,
      :class:`GFMSizing` and ``inertia_scale`` defaults).
    - ``"bare"``: a plain reading of the paper's equations (2a)-(2d): limiters off,
      τ = 0.01 s, Xe 0.15, kiv 5.86, GFMs rated at their bus load dispatching 30 % of it,
      H halved (DESIGN.md section 2, "what a plain reading gives").
    - ``"limited"``: the design notes' "both together" sizing, GFMs rated 0.3 x bus load
      dispatching 0.7 of rating, so the Pmax and current limiters engage in large events.
    """
    if name == "default":
        return ModelConfig()
    if name == "limited":
        return ModelConfig(sizing=GFMSizing(rating_factor=0.3, dispatch=0.7))
    if name == "bare":
        gfm = REGFMA1Params(Xe=0.15, kiv=5.86).unlimited(tau=0.01)
        return ModelConfig(gfm=gfm, sizing=GFMSizing(rating_factor=1.0, dispatch=0.3), inertia_scale=0.5)
    raise ValueError(f"preset name must be one of {PRESETS}; got {name!r}")
