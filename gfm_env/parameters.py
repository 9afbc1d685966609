"""Model parameters: REGFM_A1 settings, GFM sizing, and the model configuration.

Plain frozen dataclasses, validated on construction; :func:`preset` names the
configurations the calibration study uses. The equations these parameters enter are in
:mod:`gfm_env.devices`.

Per-unit conventions: generator quantities on the 100 MVA system base; inverter
controls (mp, mq, limits, Xe, Imax) on the inverter's own MVA base.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from gfm_env.case68 import F_NOM_HZ

#: Longest P-measurement delay and averaging window accepted: up to 3 cycles (25 ms), where
#: the [0/1] Padé approximant of the delay (:mod:`gfm_env.devices`) is still within 20 % in
#: magnitude of the moving average it stands for at the inverter modes (<= 8 Hz).
MAX_P_DELAY = 0.025
MAX_P_AVG_CYCLES = 3


def _check_positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = np.all(np.isfinite(value)) and (np.all(value >= 0) if allow_zero else np.all(value > 0))
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}")


@dataclass(frozen=True)
class REGFMA1Params:
    """REGFM_A1 droop grid-forming inverter parameters (inverter MVA base).

    Defaults: the REGFM_A1 values of the calibration study (``docs/calibration.md``, the
    v2 recalibration); typical values across PowerWorld, PSS/E and PSTess ``gfma.m`` are in
    brackets where they differ. TPf = 0.06 s and Xe = 0.071 follow the design notes' finding
    that a slower P measurement and a stiffer coupling bring the inverter loop's damping
    down at large mp. The P measurement is a one-cycle moving average (``p_avg_cycles=1``,
    a full-cycle DFT, 8.33 ms of delay), which the WECC REGFM_A1 specification and its
    reference implementations do not have: with it mp = 0.0235 oscillates after the paper's
    Fig. 5 event while 0.0125 stays damped. ``p_avg_cycles=None`` is REGFM_A1 as specified.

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
        p_delay: A delay on the measured P ahead of the TPf filter [s], in (0, 0.025]; None
            (REGFM_A1 as specified) for none.
        p_avg_cycles: The measured P as a moving average over this many cycles of the
            nominal 60 Hz (a full-cycle DFT for 1), in [1, 3]: a delay of N/(2 f0), the
            window's group delay (8.33 ms for one cycle). Exclusive with ``p_delay``.
        p_pade_order: How the delay is approximated: 0, its [0/1] Padé approximant (a lag
            1/(1 + sτ), one state); 1, its [1/1] one (an all-pass, one state, twice the
            derivative calls: docs/calibration.md).
    """

    mp: float | tuple[float, ...] = 0.011
    mq: float = 0.05
    TPf: float = 0.06
    TQf: float = 0.01
    TVf: float = 0.01
    Re: float = 0.0
    Xe: float = 0.071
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
    p_delay: float | None = None
    p_avg_cycles: int | None = 1
    p_pade_order: int = 0

    def __post_init__(self) -> None:
        _check_positive("mp", np.asarray(self.mp, dtype=float))
        for name in ("TPf", "TQf", "TVf", "Xe", "Imax"):
            _check_positive(name, getattr(self, name))
        for name in ("mq", "Re", "kpv", "kiv", "kppmax", "kipmax", "kpqmax", "kiqmax"):
            _check_positive(name, getattr(self, name), allow_zero=True)
        if self.p_delay is not None and not (np.isfinite(self.p_delay) and 0.0 < self.p_delay <= MAX_P_DELAY):
            raise ValueError(f"p_delay must be a finite delay in (0, {MAX_P_DELAY}] s (or None), got {self.p_delay!r}")
        if self.p_pade_order not in (0, 1) or isinstance(self.p_pade_order, bool):
            raise ValueError(f"p_pade_order must be 0 ([0/1]) or 1 ([1/1]), got {self.p_pade_order!r}")
        if self.p_avg_cycles is not None:
            if isinstance(self.p_avg_cycles, bool) or not isinstance(self.p_avg_cycles, (int, np.integer)) \
                    or not 1 <= self.p_avg_cycles <= MAX_P_AVG_CYCLES:
                raise ValueError(f"p_avg_cycles must be an integer number of cycles in [1, {MAX_P_AVG_CYCLES}] "
                                 f"(or None), got {self.p_avg_cycles!r}")
            if self.p_delay is not None:
                raise ValueError("give p_delay or p_avg_cycles, not both: an N-cycle average is a delay of N/(2 f0) "
                                 "(the default has p_avg_cycles=1; pass p_avg_cycles=None with p_delay)")
        for lo, hi in (("Pmin", "Pmax"), ("Qmin", "Qmax"), ("Emin", "Emax")):
            if not getattr(self, lo) < getattr(self, hi):
                raise ValueError(f"{lo}={getattr(self, lo)} must be below {hi}={getattr(self, hi)}")

    @property
    def p_measurement_delay(self) -> float:
        """The delay on the measured P [s], from ``p_delay`` or ``p_avg_cycles``; 0 for none."""
        if self.p_avg_cycles is not None:
            return self.p_avg_cycles / (2.0 * F_NOM_HZ)
        return 0.0 if self.p_delay is None else float(self.p_delay)

    def unlimited(self, tau: float | None = None) -> REGFMA1Params:
        """The paper's equations (2a)-(2d): limiters off, no P-measurement delay, optionally
        TPf = TQf = TVf = tau."""
        out = replace(self, p_limiter=False, q_limiter=False, current_limiter=False, Emin=-1e3, Emax=1e3,
                      p_delay=None, p_avg_cycles=None)
        return out if tau is None else replace(out, TPf=tau, TQf=tau, TVf=tau)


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


#: The machine models :attr:`ModelConfig.machines` chooses from.
MACHINE_KINDS = ("classical", "detailed")


@dataclass(frozen=True)
class ModelConfig:
    """Everything that defines the dynamic model apart from topology and disturbance.

    Attributes:
        gfm: REGFM_A1 parameters.
        sizing: GFM rating and dispatch.
        inertia_scale: Factor on every SG's H (the paper lowers the inertia) [-].
        damping_scale: Factor on the tabled SG damping D [-].
        machines: ``"classical"`` (the default: E' behind X'd, the swing equation) or
            ``"detailed"`` (the grid's DYR models: GENROU, GENSAL with their exciters,
            stabilisers and governors, :mod:`gfm_env.machines`; a PSS/E grid only). Their H
            and D (from the records) are scaled by ``inertia_scale`` and ``damping_scale``
            as the classical machines' are.
    """

    gfm: REGFMA1Params = field(default_factory=REGFMA1Params)
    sizing: GFMSizing = field(default_factory=GFMSizing)
    inertia_scale: float = 0.37
    damping_scale: float = 1.0
    machines: str = "classical"

    def __post_init__(self) -> None:
        _check_positive("inertia_scale", self.inertia_scale)
        _check_positive("damping_scale", self.damping_scale, allow_zero=True)
        if self.machines not in MACHINE_KINDS:
            raise ValueError(f"machines must be one of {', '.join(map(repr, MACHINE_KINDS))}, got {self.machines!r}")
        if self.gfm.p_limiter and not self.sizing.dispatch < self.gfm.Pmax:
            raise ValueError(f"sizing.dispatch={self.sizing.dispatch} must be below gfm.Pmax={self.gfm.Pmax} (the "
                             "set-point is a fraction of the rating, as Pmax is)")

    def _canonical_fields(self) -> dict[str, object]:
        """The fields as :func:`gfm_env.provenance.content_hash` sees them: the default
        ``machines="classical"`` left out, so every configuration made before the field
        hashes as it did."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        if self.machines == "classical":
            del out["machines"]
        return out

    def replace(self, **changes: object) -> ModelConfig:
        """A copy with top-level fields or REGFM_A1 fields (by name) changed."""
        gfm_names = {f.name for f in fields(REGFMA1Params)}
        gfm_changes = {k: v for k, v in changes.items() if k in gfm_names}
        top = {k: v for k, v in changes.items() if k not in gfm_names}
        cfg = replace(self, **top)
        return replace(cfg, gfm=replace(cfg.gfm, **gfm_changes)) if gfm_changes else cfg


PRESETS = ("default", "v1", "bare", "limited")


def preset(name: str) -> ModelConfig:
    """Named model configurations.

    - ``"default"``: the calibrated configuration (:class:`REGFMA1Params`,
      :class:`GFMSizing` and ``inertia_scale`` defaults).
    - ``"v1"``: the default model of the v0 and v1 env ids (until the v2 recalibration):
      no P-measurement delay, TPf 0.05 s, Xe 0.08, ``inertia_scale`` 0.3; results published with
      those ids reproduce with it.
    - ``"bare"``: a plain reading of the paper's equations (2a)-(2d): limiters off,
      τ = 0.01 s, Xe 0.15, kiv 5.86, GFMs rated at their bus load dispatching 30 % of it,
      H halved (DESIGN.md section 2, "what a plain reading gives").
    - ``"limited"``: the design notes' "both together" sizing, GFMs rated 0.3 x bus load
      dispatching 0.7 of rating, so the Pmax and current limiters engage in large events.
    """
    if name == "default":
        return ModelConfig()
    if name == "v1":
        return ModelConfig(gfm=REGFMA1Params(TPf=0.05, Xe=0.08, p_avg_cycles=None), inertia_scale=0.3)
    if name == "limited":
        return ModelConfig(sizing=GFMSizing(rating_factor=0.3, dispatch=0.7))
    if name == "bare":
        gfm = REGFMA1Params(Xe=0.15, kiv=5.86).unlimited(tau=0.01)
        return ModelConfig(gfm=gfm, sizing=GFMSizing(rating_factor=1.0, dispatch=0.3), inertia_scale=0.5)
    raise ValueError(f"preset name must be one of {PRESETS}; got {name!r}")
