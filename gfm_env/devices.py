"""Devices: classical synchronous generators and REGFM_A1 droop grid-forming inverters.

The equations of each device are written here once, as compiled (numba) functions of one
row's state vector; the solver (:mod:`gfm_env.solver`), the network interface
(:mod:`gfm_env.interface`), the small-signal analysis and the reference integrations in
the tests all call these same functions. The classes hold each device type's parameters
as arrays over its units and find the equilibrium (``init``); ``pack`` lays the
parameters out as the flat arrays the compiled functions read.

Row state layout (:class:`StateLayout`): SG ``delta`` (ns), SG ``domega`` (ns), then one
block of ng values per name in :data:`GFM_STATES`; compiled code indexes it through
:func:`gfm_index` only. The packed parameter arrays follow name tuples the same way
(:data:`SG_ROWS`, :data:`GFM_ROWS`, :data:`SCALARS`), and the index constants are looked up
in them. Adding a GFM state is one change here: its name in
:data:`GFM_STATES` (before ``xpm``, which stays last: the solver leaves that block out of
its error norm when there is no P-measurement delay, so such models step exactly as they
did before it existed), its index, its equation in :func:`gfm_derivatives` and its
equilibrium value in :meth:`REGFMA1.init`. The limiters' switching logic (which modes
hold, where they switch) is in :mod:`gfm_env.modes`.

Per-unit conventions: generator quantities on the 100 MVA system base; inverter
controls (mp, mq, limits, Xe, Imax) on the inverter's own MVA base, converted at the
network interface. Parameters are in :mod:`gfm_env.parameters` (re-exported here).
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from gfm_env.case68 import OMEGA_B
from gfm_env.machines import detailed_derivatives, detailed_emfs
from gfm_env.parameters import PRESETS, GFMSizing, ModelConfig, REGFMA1Params, preset

__all__ = ["ClassicalGenerator", "REGFMA1", "GFM_STATES", "SG_STATES", "REGFMA1Params", "GFMSizing", "ModelConfig",
           "PRESETS", "preset"]

#: Fast-math flags of the compiled equations: no 'nnan'/'ninf', so divergence is detected.
#: ``GFM_ENV_FASTMATH=0`` compiles strict IEEE code instead, for ``scripts/cross_target.py``,
#: which measures what the flags cost and whether targets then agree. numba's on-disk cache
#: does not key on the flags, so that setting needs a cache folder of its own.
FASTMATH: set[str] | bool = {"reassoc", "contract", "nsz", "arcp"}
if os.environ.get("GFM_ENV_FASTMATH", "1") == "0":
    if "NUMBA_CACHE_DIR" not in os.environ:
        raise ImportError("GFM_ENV_FASTMATH=0 needs NUMBA_CACHE_DIR set to a folder of its own: numba's cache does "
                          "not key on the fastmath flags, so the default cache would load the other build")
    FASTMATH = False
#: Modules whose compiled functions call each other. numba keys each cached function on
#: its own file only, so an edit here would leave callers in the other files running
#: the old callee from the cache.
COMPILED_MODULES = ("devices.py", "modes.py", "interface.py", "model.py", "solver.py", "machines.py")


def drop_stale_compile_cache(folder: Path = Path(__file__).parent) -> bool:
    """Delete numba's on-disk cache of the compiled modules when any of their sources changed.

    Called once at import, before anything is compiled. The sources' hash is kept next
    to the cache (``__pycache__/numba_sources.sha256``). A read-only install (numba then
    caches elsewhere) is left alone. Returns True if a stale cache was dropped.
    """
    cache = folder / "__pycache__"
    digest = hashlib.sha256(b"".join((folder / name).read_bytes() for name in COMPILED_MODULES)).hexdigest()
    stamp = cache / "numba_sources.sha256"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return False
        stale = [f for f in cache.glob("*") if f.suffix in (".nbi", ".nbc") and f.name.split(".")[0] in
                 {name[:-3] for name in COMPILED_MODULES}] if cache.exists() else []
        for f in stale:
            f.unlink()
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
        return bool(stale)
    except OSError:
        return False


drop_stale_compile_cache()

SG_STATES = ("delta", "domega")
N_SG_STATES = len(SG_STATES)
#: State order of one REGFM_A1 unit (one block of ng values each in the row state).
GFM_STATES = ("delta", "Pf", "Qf", "Vf", "xv", "xpmax", "xpmin", "xqmax", "xqmin", "xpm")


def _indices(names: tuple[str, ...], *wanted: str) -> tuple[int, ...]:
    """The positions of ``wanted`` in ``names``: index constants that follow the name tuple
    they index, so a reordered or inserted name cannot leave a constant pointing elsewhere."""
    return tuple(names.index(name) for name in wanted)


DELTA, PF, QF, VF, XV, XPMAX, XPMIN, XQMAX, XQMIN, XPM = _indices(GFM_STATES, *GFM_STATES)

#: Limiter modes of a unit, rows of the (N_MODES, ng) ``modes`` array: the integrators
#: xv, xpmax, xpmin, xqmax, xqmin held at their bound, then the Pmax, Pmin, Qmax, Qmin PI
#: branches acting (their min/max passes the value through). A mode is 1.0 (set) or 0.0,
#: tested as ``modes[m, j] > 0.0``.
MODES = ("hold_xv", "hold_xpmax", "hold_xpmin", "hold_xqmax", "hold_xqmin", "on_pmax", "on_pmin", "on_qmax", "on_qmin")
HOLD_XV, HOLD_XPMAX, HOLD_XPMIN, HOLD_XQMAX, HOLD_XQMIN, ON_PMAX, ON_PMIN, ON_QMAX, ON_QMIN = _indices(MODES, *MODES)
N_MODES = len(MODES)

#: The scalar REGFM_A1 parameters the compiled equations read, in the order of the vector
#: :meth:`REGFMA1.pack` returns: fields of :class:`REGFMA1Params` (the limiter switches as
#: 1.0/0.0), then the P-measurement delay's feed-through ``pmd`` and time constant ``pmt`` [s]
#: (0: no delay), which :func:`pade_delay` derives from the parameters.
SCALAR_FIELDS = ("mq", "TPf", "TQf", "TVf", "kpv", "kiv", "Emax", "Emin", "Pmax", "Pmin", "kppmax", "kipmax",
                 "Qmax", "Qmin", "kpqmax", "kiqmax", "p_limiter", "q_limiter", "current_limiter")
SCALARS = (*SCALAR_FIELDS, "pmd", "pmt")
MQ, TPF, TQF, TVF, KPV, KIV, EMAX, EMIN, PMAX, PMIN = _indices(
    SCALARS, "mq", "TPf", "TQf", "TVf", "kpv", "kiv", "Emax", "Emin", "Pmax", "Pmin")
KPPMAX, KIPMAX, QMAX, QMIN, KPQMAX, KIQMAX, PLIM, QLIM, ILIM = _indices(
    SCALARS, "kppmax", "kipmax", "Qmax", "Qmin", "kpqmax", "kiqmax", "p_limiter", "q_limiter", "current_limiter")
PMD, PMT = _indices(SCALARS, "pmd", "pmt")
#: Rows of the per-unit parameter arrays, each an attribute of its device class.
SG_ROWS = ("M", "D", "E", "Pm")
SG_M, SG_D, SG_E, SG_PM = _indices(SG_ROWS, *SG_ROWS)
N_SG_ROWS = len(SG_ROWS)
GFM_ROWS = ("S", "Pset", "Qset", "Vset", "Zr", "Zx", "Imax_sys")
G_S, G_PSET, G_QSET, G_VSET, G_ZR, G_ZX, G_IMAX = _indices(GFM_ROWS, *GFM_ROWS)


@dataclass(frozen=True)
class StateLayout:
    """Where each device type's states sit in a row state vector: the SG blocks
    (:data:`SG_STATES`, ``n_sg`` values each), then the GFM blocks (:data:`GFM_STATES`,
    ``n_gfm`` values each). Block ``k`` of the GFMs starts at ``2 n_sg + k n_gfm``; the
    compiled equations read it through :func:`gfm_index`, Python code through :meth:`block`.

    >>> layout = StateLayout(n_sg=16, n_gfm=35)
    >>> layout.block("gfm", "Pf")
    slice(67, 102, None)
    """

    n_sg: int
    n_gfm: int
    n_extra: int = 0  # detailed machines: their further states, after the GFM blocks

    @property
    def devices(self) -> dict[str, tuple[int, int, tuple[str, ...]]]:
        """Each device type's (offset, count, block names)."""
        return {"sg": (0, self.n_sg, SG_STATES), "gfm": (N_SG_STATES * self.n_sg, self.n_gfm, GFM_STATES)}

    @property
    def extra_offset(self) -> int:
        """Where the detailed machines' further states start."""
        return N_SG_STATES * self.n_sg + len(GFM_STATES) * self.n_gfm

    @property
    def n_states(self) -> int:
        return self.extra_offset + self.n_extra

    def block(self, device: str, name: str) -> slice:
        """The slice of block ``name`` of device type ``device`` ("sg" or "gfm")."""
        if device not in self.devices:
            raise ValueError(f"device must be one of {sorted(self.devices)}; got {device!r}")
        offset, count, names = self.devices[device]
        if name not in names:
            raise ValueError(f"{device} state must be one of {names}; got {name!r}")
        start = offset + names.index(name) * count
        return slice(start, start + count)

    def names(self) -> list[str]:
        """A name for every state, ``"gfm.Pf[3]"`` say, in state order."""
        return [f"{device}.{name}[{i}]" for device, (_, count, names) in self.devices.items() for name in names
                for i in range(count)] + [f"sg.extra[{i}]" for i in range(self.n_extra)]


@dataclass(frozen=True, eq=False)
class ClassicalGenerator:
    """Classical synchronous generators: E' behind x'd, swing equation (paper eq. 1).

    ``M dΔω/dt = Pm - Pe - D Δω``, ``dδ/dt = ω_b Δω`` with Δω = ω - 1 [pu]; system base
    (:func:`sg_derivatives`).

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

    state_names = SG_STATES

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

    def pack(self) -> np.ndarray:
        """Per-unit parameters (4, n), one row per name in :data:`SG_ROWS`."""
        return np.ascontiguousarray(np.stack([getattr(self, row) for row in SG_ROWS]))


@dataclass(frozen=True, eq=False)
class REGFMA1:
    """REGFM_A1 droop grid-forming inverters, vectorised over units.

    Voltage source E∠δ behind Re + jXe at the terminal bus (WECC REGFM_A1, PNNL):

    - P measurement (an option REGFM_A1 lacks, :attr:`REGFMA1Params.p_measurement_delay`):
      a delay τ on the measured P as a Padé approximant d + (1 - d)/(1 + s Tz)
      (:func:`pade_delay`): ``xpm' = (P - xpm)/Tz`` and the TPf filter fed with
      ``Pm = d P + (1 - d) xpm``; with τ = 0, Pm = P;
    - filters: ``Pf' = (Pm - Pf)/TPf``, ``Qf' = (Q - Qf)/TQf``, ``Vf' = (|Vt| - Vf)/TVf``;
    - P-f droop: ``Δω = mp (Pset - Pf) + ΔPmax + ΔPmin``, ``δ' = ω_b Δω``, with ΔPmax =
      min(0, kppmax (Pmax - Pf) + xpmax) and ΔPmin = max(0, kppmax (Pmin - Pf) + xpmin),
      PI integrators (kipmax) with anti-windup at 0;
    - Q-V droop: ``Vref = Vset + mq (Qset - Qf) + ΔQmax + ΔQmin`` (kpqmax, kiqmax);
    - voltage PI (Vflag = 1): ``E = kpv (Vref - Vf) + xv``, ``xv' = kiv (Vref - Vf)``,
      E and xv limited to [Emin, Emax] with anti-windup;
    - current limit |I| <= Imax, at the network interface (:mod:`gfm_env.interface`): a
      limited unit injects Imax at the angle of its unlimited current.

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
    def Zr(self) -> np.ndarray:
        """Coupling resistance on the system base [pu]."""
        return self.Z.real

    @property
    def Zx(self) -> np.ndarray:
        """Coupling reactance on the system base [pu]."""
        return self.Z.imag

    @property
    def Imax_sys(self) -> np.ndarray:
        """Current limit on the system base [pu]."""
        return self.p.Imax * self.S

    @classmethod
    def init(cls, p: REGFMA1Params, S: np.ndarray, V: np.ndarray, S_inj: np.ndarray
             ) -> tuple[REGFMA1, np.ndarray]:
        """Units and equilibrium states (len(GFM_STATES), n) from terminal voltage and injection.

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
        x0 = np.zeros((len(GFM_STATES), len(S)))  # the limiter integrators start at 0
        x0[DELTA], x0[PF], x0[QF], x0[VF], x0[XV], x0[XPM] = np.angle(E), P0, Q0, np.abs(V), np.abs(E), P0
        return dev, x0

    def pack(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-unit parameters (7, n), one row per name in :data:`GFM_ROWS` (system base), and
        the scalar parameter vector, one entry per name in :data:`SCALARS`."""
        p = self.p
        gp = np.ascontiguousarray(np.stack([np.asarray(getattr(self, row), dtype=float) for row in GFM_ROWS]))
        sc = np.array([float(getattr(p, name)) for name in SCALAR_FIELDS]
                      + list(pade_delay(p.p_measurement_delay, p.p_pade_order)))
        return gp, sc


def pade_delay(tau: float, order: int = 0) -> tuple[float, float]:
    """(d, Tz) of the delay e^(-sτ) as d + (1 - d)/(1 + s Tz): its [0/1] Padé approximant
    1/(1 + sτ) (d = 0, Tz = τ) or its [1/1] one (1 - sτ/2)/(1 + sτ/2) (d = -1, Tz = τ/2);
    (1, 0), a pass-through, for τ = 0. The [1/1] form's pole at -2/τ halves the explicit
    step (docs/calibration.md), so [0/1] is the default."""
    if tau <= 0.0:
        return (1.0, 0.0)
    return (0.0, tau) if order == 0 else (-1.0, tau / 2.0)


# -- the equations, per unit of one row ----------------------------------------------------
@njit(cache=True, fastmath=FASTMATH, inline="always")
def gfm_index(k: int, j: int, ns: int, ng: int) -> int:
    """Index of state block ``k`` (an index of GFM_STATES) of GFM ``j`` in a row state
    (:class:`StateLayout`, for ns SGs and ng GFMs)."""
    return N_SG_STATES * ns + k * ng + j


@njit(cache=True, fastmath=FASTMATH, inline="always")
def gfm_state(x: np.ndarray, k: int, j: int, ns: int, ng: int) -> float:
    """State block ``k`` (an index of GFM_STATES) of GFM ``j`` in row state ``x``."""
    return x[gfm_index(k, j, ns, ng)]


@njit(cache=True, fastmath=FASTMATH, inline="always")
def sg_emfs(x: np.ndarray, sgp: np.ndarray, Er: np.ndarray, Ei: np.ndarray) -> None:
    """Internal voltages E'∠δ of every SG into ``Er[:ns]``, ``Ei[:ns]`` [pu] (detailed machines,
    whose packed parameters have more rows than :data:`SG_ROWS`: their sub-transient sources,
    :func:`gfm_env.machines.detailed_emfs`)."""
    if sgp.shape[0] > N_SG_ROWS:
        detailed_emfs(x, sgp, Er, Ei)
        return
    for i in range(sgp.shape[1]):
        Er[i] = sgp[SG_E, i] * math.cos(x[i])
        Ei[i] = sgp[SG_E, i] * math.sin(x[i])


@njit(cache=True, fastmath=FASTMATH, inline="always")
def sg_derivatives(x: np.ndarray, sgp: np.ndarray, Er: np.ndarray, Ei: np.ndarray, Ir: np.ndarray, Ii: np.ndarray,
                   dx: np.ndarray) -> None:
    """Swing equations of every SG given the source voltages and currents [pu, system base]
    (detailed machines: :func:`gfm_env.machines.detailed_derivatives`)."""
    if sgp.shape[0] > N_SG_ROWS:
        detailed_derivatives(x, sgp, Er, Ei, Ir, Ii, OMEGA_B, dx)
        return
    ns = sgp.shape[1]
    for i in range(ns):
        Pe = Er[i] * Ir[i] + Ei[i] * Ii[i]
        dw = x[ns + i]
        dx[i] = OMEGA_B * dw
        dx[ns + i] = (sgp[SG_PM, i] - Pe - sgp[SG_D, i] * dw) / sgp[SG_M, i]


# Helpers with branches take scalars only: inlined into a loop over units, one that takes
# arrays costs numba a reference count per array and iteration, and the loop does not
# vectorise (gfm_vref as one such function: 0.83 us for the 35 units, against 0.07 us).
@njit(cache=True, fastmath=FASTMATH, inline="always")
def max_branch_arg(kp: float, bound: float, value: float, integrator: float) -> float:
    """Signed argument of a max-limiter PI branch (Pmax, Qmax): > 0 when the branch acts
    (its min(., 0) passes ``kp (bound - value) + integrator`` through)."""
    return -(kp * (bound - value) + min(integrator, 0.0))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def min_branch_arg(kp: float, bound: float, value: float, integrator: float) -> float:
    """Signed argument of a min-limiter PI branch (Pmin, Qmin): > 0 when the branch acts
    (its max(., 0) passes ``kp (bound - value) + integrator`` through)."""
    return kp * (bound - value) + max(integrator, 0.0)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def limited_droop(value: float, on_max: bool, on_min: bool, arg_max: float, arg_min: float) -> float:
    """A droop output with its acting limiter branches: less the max branch, plus the min one."""
    if on_max:
        value -= arg_max
    if on_min:
        value += arg_min
    return value


@njit(cache=True, fastmath=FASTMATH, inline="always")
def gfm_vref(x: np.ndarray, j: int, ns: int, ng: int, gp: np.ndarray, sc: np.ndarray, modes: np.ndarray) -> float:
    """Voltage reference of GFM ``j``: Q-V droop plus the acting Q limiter branches [pu]."""
    Qf = gfm_state(x, QF, j, ns, ng)
    droop = gp[G_VSET, j] + sc[MQ] * (gp[G_QSET, j] - Qf)
    return limited_droop(droop, modes[ON_QMAX, j] > 0.0, modes[ON_QMIN, j] > 0.0,
                         max_branch_arg(sc[KPQMAX], sc[QMAX], Qf, gfm_state(x, XQMAX, j, ns, ng)),
                         min_branch_arg(sc[KPQMAX], sc[QMIN], Qf, gfm_state(x, XQMIN, j, ns, ng)))


#: The GFM state blocks :func:`gfm_omega` reads, each with the limiter mode under which it
#: reads it (-1: always). For a frequency-only record the solver interpolates only these,
#: and the SG speeds; a block whose mode no unit is in is not read.
OMEGA_STATES = ((PF, -1), (XPMAX, ON_PMAX), (XPMIN, ON_PMIN))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def gfm_omega(x: np.ndarray, j: int, ns: int, ng: int, mp: np.ndarray, gp: np.ndarray, sc: np.ndarray,
              modes: np.ndarray) -> float:
    """Frequency deviation Δω of GFM ``j``: P-f droop plus the acting P limiter branches [pu]."""
    Pf = gfm_state(x, PF, j, ns, ng)
    return limited_droop(mp[j] * (gp[G_PSET, j] - Pf), modes[ON_PMAX, j] > 0.0, modes[ON_PMIN, j] > 0.0,
                         max_branch_arg(sc[KPPMAX], sc[PMAX], Pf, gfm_state(x, XPMAX, j, ns, ng)),
                         min_branch_arg(sc[KPPMAX], sc[PMIN], Pf, gfm_state(x, XPMIN, j, ns, ng)))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def gfm_emf_magnitude(x: np.ndarray, j: int, ns: int, ng: int, sc: np.ndarray, vref: float) -> float:
    """|E| of GFM ``j``: the voltage PI with its integrator and output in [Emin, Emax] [pu]."""
    emag = sc[KPV] * (vref - gfm_state(x, VF, j, ns, ng))
    emag += min(max(gfm_state(x, XV, j, ns, ng), sc[EMIN]), sc[EMAX])
    return min(max(emag, sc[EMIN]), sc[EMAX])


@njit(cache=True, fastmath=FASTMATH, inline="always")
def gfm_emfs(x: np.ndarray, ns: int, gp: np.ndarray, sc: np.ndarray, modes: np.ndarray, vref: np.ndarray,
             Er: np.ndarray, Ei: np.ndarray, emag: np.ndarray) -> None:
    """Voltage references and internal voltages E∠δ of every GFM: ``vref``, ``emag`` (ng,) and
    ``Er[ns:]``, ``Ei[ns:]`` [pu]."""
    ng = gp.shape[1]
    for j in range(ng):
        vref[j] = gfm_vref(x, j, ns, ng, gp, sc, modes)
        emag[j] = gfm_emf_magnitude(x, j, ns, ng, sc, vref[j])
        angle = gfm_state(x, DELTA, j, ns, ng)
        Er[ns + j] = emag[j] * math.cos(angle)
        Ei[ns + j] = emag[j] * math.sin(angle)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def gfm_derivatives(x: np.ndarray, ns: int, mp: np.ndarray, gp: np.ndarray, sc: np.ndarray, modes: np.ndarray,
                    P: np.ndarray, Q: np.ndarray, Vt: np.ndarray, vref: np.ndarray, dx: np.ndarray) -> None:
    """dx/dt of every GFM given terminal P, Q [pu, inverter base], |Vt| [pu] and ``vref`` (ng,)."""
    ng = gp.shape[1]
    p_on, q_on = sc[PLIM] > 0.0, sc[QLIM] > 0.0
    for j in range(ng):
        Pf = gfm_state(x, PF, j, ns, ng)
        Qf = gfm_state(x, QF, j, ns, ng)
        Vf = gfm_state(x, VF, j, ns, ng)
        dx[gfm_index(DELTA, j, ns, ng)] = OMEGA_B * gfm_omega(x, j, ns, ng, mp, gp, sc, modes)
        if sc[PMT] > 0.0:  # the delayed measurement
            xpm = gfm_state(x, XPM, j, ns, ng)
            dx[gfm_index(XPM, j, ns, ng)] = (P[j] - xpm) / sc[PMT]
            dx[gfm_index(PF, j, ns, ng)] = (sc[PMD] * P[j] + (1.0 - sc[PMD]) * xpm - Pf) / sc[TPF]
        else:
            dx[gfm_index(XPM, j, ns, ng)] = 0.0
            dx[gfm_index(PF, j, ns, ng)] = (P[j] - Pf) / sc[TPF]
        dx[gfm_index(QF, j, ns, ng)] = (Q[j] - Qf) / sc[TQF]
        dx[gfm_index(VF, j, ns, ng)] = (Vt[j] - Vf) / sc[TVF]
        dx[gfm_index(XV, j, ns, ng)] = 0.0 if modes[HOLD_XV, j] > 0.0 else sc[KIV] * (vref[j] - Vf)
        dx[gfm_index(XPMAX, j, ns, ng)] = (0.0 if modes[HOLD_XPMAX, j] > 0.0 or not p_on
                                         else sc[KIPMAX] * (sc[PMAX] - Pf))
        dx[gfm_index(XPMIN, j, ns, ng)] = (0.0 if modes[HOLD_XPMIN, j] > 0.0 or not p_on
                                         else sc[KIPMAX] * (sc[PMIN] - Pf))
        dx[gfm_index(XQMAX, j, ns, ng)] = (0.0 if modes[HOLD_XQMAX, j] > 0.0 or not q_on
                                         else sc[KIQMAX] * (sc[QMAX] - Qf))
        dx[gfm_index(XQMIN, j, ns, ng)] = (0.0 if modes[HOLD_XQMIN, j] > 0.0 or not q_on
                                         else sc[KIQMAX] * (sc[QMIN] - Qf))
