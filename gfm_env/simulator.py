"""The simulation driver: B disturbance events in one call, each with its own gain(s).

:func:`simulate` validates the batch, lays out each event's piecewise-constant network
segments (:class:`_Segments`), hands them to an engine and returns a :class:`Trajectory`.
The engines integrate the same compiled right-hand side (:func:`gfm_env.interface.rhs`):
``"numba"`` is the solver (:mod:`gfm_env.solver`, each row with its own adaptive step);
``"numpy"`` is a batch-shared-step Dormand-Prince in numpy (:mod:`gfm_env.integrate`),
kept as a second integrator. The system itself is assembled in :mod:`gfm_env.system`
(:class:`System` and :func:`get_system` are re-exported here).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from gfm_env.case68 import F_NOM_HZ
from gfm_env.devices import SCALARS
from gfm_env.integrate import SolverState, SolverStats, dopri5_segment
from gfm_env.model import ANGLE_LIMIT, N_RECORD_NET, OMEGA_LIMIT, Batch, Record
from gfm_env.scenarios import Disturbance, default_disturbance
from gfm_env.solver import ensure_compiled, integrate_batch
from gfm_env.system import System, get_system

__all__ = ["simulate", "Trajectory", "System", "get_system", "OMEGA_LIMIT", "ANGLE_LIMIT"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Result of :func:`simulate` for B events sampled on a common time grid.

    Frequencies are deviations from nominal in pu (multiply by 60 for Hz). After a row
    goes unstable its samples are NaN from ``t_fail`` on.

    Attributes:
        t: Sample times (n_t,) [s].
        dw_sg: SG speed deviations (B, n_t, 16) [pu].
        dw_gfm: GFM frequency deviations (B, n_t, 35) [pu].
        dw_coi: SG centre-of-inertia frequency deviation (B, n_t) [pu].
        stable: False where the row diverged (B,).
        t_fail: Time the row was declared unstable (inf if stable) (B,) [s].
        mp: Droop gains used (B, 35) [pu].
        topology: Topology name.
        disturbances: The B events.
        P_gfm, Q_gfm: GFM terminal powers (B, n_t, 35) [pu, inverter base] (record="full").
        V_gfm: GFM terminal voltage magnitudes (B, n_t, 35) [pu] (record="full").
        n_limited: GFMs in current limit per sample (B, n_t) (record="full").
        stats: Integrator work counters.
    """

    t: np.ndarray
    dw_sg: np.ndarray
    dw_gfm: np.ndarray
    dw_coi: np.ndarray
    stable: np.ndarray
    t_fail: np.ndarray
    mp: np.ndarray
    topology: str
    disturbances: tuple[Disturbance, ...]
    P_gfm: np.ndarray | None = None
    Q_gfm: np.ndarray | None = None
    V_gfm: np.ndarray | None = None
    n_limited: np.ndarray | None = None
    stats: SolverStats = field(default_factory=SolverStats)

    @property
    def batch_size(self) -> int:
        return self.dw_coi.shape[0]

    def frequency_hz(self, signal: Literal["coi", "gfm", "sg"] = "coi") -> np.ndarray:
        """Absolute frequency [Hz]: COI (B, n_t), or per unit (B, n_t, n) for gfm / sg."""
        dw = {"coi": self.dw_coi, "gfm": self.dw_gfm, "sg": self.dw_sg}[signal]
        return F_NOM_HZ * (1.0 + dw)


def _as_batch(system: System, disturbance: Disturbance | Sequence[Disturbance] | None, mp: object
              ) -> tuple[tuple[Disturbance, ...], np.ndarray]:
    """Broadcast events and gains to a batch; validate both."""
    if disturbance is None:
        events: tuple[Disturbance, ...] = (default_disturbance(),)
    elif isinstance(disturbance, Disturbance):
        events = (disturbance,)
    else:
        events = tuple(disturbance)
        if len(events) == 0:
            raise ValueError("disturbance must be a Disturbance or a non-empty sequence of them")
    mp_arr = system.mp_default[None, :] if mp is None else np.asarray(mp, dtype=float)
    if mp_arr.ndim == 0:
        mp_arr = np.full((1, system.n_gfm), float(mp_arr))
    elif mp_arr.ndim == 1:
        mp_arr = np.repeat(mp_arr[:, None], system.n_gfm, axis=1)
    elif mp_arr.ndim != 2 or mp_arr.shape[1] != system.n_gfm:
        raise ValueError(
            f"mp must be a scalar, shape (B,) or shape (B, {system.n_gfm}); got shape {mp_arr.shape}"
        )
    if not np.all(np.isfinite(mp_arr)) or np.any(mp_arr <= 0):
        raise ValueError(f"mp must be finite and > 0 pu (typical 0.003-0.05); got {mp_arr.ravel()[:5]}...")
    B = max(len(events), len(mp_arr))
    if len(events) not in (1, B) or len(mp_arr) not in (1, B):
        raise ValueError(f"batch mismatch: {len(events)} disturbances and {len(mp_arr)} mp rows")
    for ev in set(events):
        system.validate(ev)
    events = events * B if len(events) == 1 else events
    mp_arr = np.repeat(mp_arr, B, axis=0) if len(mp_arr) == 1 else mp_arr
    return events, np.ascontiguousarray(mp_arr)


def simulate(
    system: System,
    disturbance: Disturbance | Sequence[Disturbance] | None = None,
    mp: float | np.ndarray | None = None,
    *,
    t_end: float = 10.0,
    dt_out: float = 0.01,
    rtol: float = 1e-5,
    atol: float = 1e-8,
    fixed_step: float | None = None,
    record: Literal["frequency", "full"] = "frequency",
    engine: Literal["numba", "numpy"] = "numba",
    gfm: dict[str, float | np.ndarray] | None = None,
    mq: float | np.ndarray | None = None,
) -> Trajectory:
    """Simulate B disturbance events from equilibrium, in one batched integration.

    Args:
        system: The system (topology and model) the events happen in.
        disturbance: One event (shared by all rows) or one per row; default
            :func:`gfm_env.scenarios.default_disturbance`.
        mp: P-f droop gain [pu]: scalar, one per row (B,), or per row and GFM (B, 35);
            default the configuration's ``mp``.
        t_end: Window length [s].
        dt_out: Sampling interval of the output (and of the metrics) [s].
        rtol, atol: Integrator tolerances (adaptive Dormand-Prince 5(4)); the defaults
            keep frequencies within 2e-7 pu of SciPy's DOP853 at rtol 1e-10 on the reference
            events, limiter and current-limit switches included (``gfm-env bench``).
        fixed_step: Fixed integration step [s] instead of adaptive stepping.
        record: ``"frequency"`` (frequencies only) or ``"full"`` (also GFM P, Q, V).
        engine: ``"numba"``: the compiled solver, each row with its own adaptive step
            (fast; a batch row equals its single run exactly); ``"numpy"``: a numpy
            Dormand-Prince with one step shared by the batch, on the same compiled
            right-hand side (limiter modes from each state, no switch location).
        gfm: Per-row values of REGFM_A1 scalars, by name (:data:`ROW_SCALARS`: ``mq``,
            the filter time constants, the voltage-PI and limiter gains), each a scalar or
            one per row (B,); default the configuration's. None of them moves the
            equilibrium (their blocks sit at rest there), so the rows share the system's
            initial state. Needs ``engine="numba"``.
        mq: The same as ``gfm={"mq": mq}`` (the keyword before ``gfm`` existed).

    Returns:
        The trajectory. Divergence never raises: the row gets ``stable=False``.

    Raises:
        ValueError: Bad window, sampling, tolerance, gain (mp), per-row scalar (its name
            and range) or disturbance.
    """
    if not (np.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end (window) must be finite and > 0 s, got {t_end!r}")
    if not (np.isfinite(dt_out) and 0 < dt_out <= t_end):
        raise ValueError(f"dt_out must be in (0, t_end={t_end}] s, got {dt_out!r}")
    if not (0 < rtol < 1 and 0 < atol < 1):
        raise ValueError(f"rtol and atol must be in (0, 1), got rtol={rtol!r}, atol={atol!r}")
    if fixed_step is not None and not (np.isfinite(fixed_step) and 0 < fixed_step <= t_end):
        raise ValueError(f"fixed_step must be in (0, t_end] s, got {fixed_step!r}")
    if record not in ("frequency", "full"):
        raise ValueError(f"record must be 'frequency' or 'full', got {record!r}")
    if engine not in ("numba", "numpy"):
        raise ValueError(f"engine must be 'numba' or 'numpy', got {engine!r}")
    events, mp_arr = _as_batch(system, disturbance, mp)
    B = len(events)
    overrides = dict(gfm or {})
    if mq is not None:
        if "mq" in overrides:
            raise ValueError("give mq or gfm={'mq': ...}, not both")
        overrides["mq"] = mq
    rows = _row_scalars(overrides, B, engine)
    n_t = int(round(t_end / dt_out)) + 1
    t_out = np.linspace(0.0, (n_t - 1) * dt_out, n_t)
    if engine == "numba":
        rec, alive, t_fail, stats = _run_numba(system, events, mp_arr, t_out, rtol, atol, fixed_step, record == "full",
                                               rows)
    else:
        rec, alive, t_fail, stats = _run_numpy(system, events, mp_arr, t_out, rtol, atol, fixed_step, record == "full")
    M = system.sg.M
    dw_coi = rec["dw_sg"] @ M / M.sum()
    if not np.all(alive):
        logger.debug("%d of %d events unstable in %s", int((~alive).sum()), B, system.topology)
    return Trajectory(
        t=t_out, dw_coi=dw_coi, stable=alive, t_fail=t_fail, mp=mp_arr,
        topology=system.topology, disturbances=events, stats=stats, **rec,
    )


class _Segments:
    """Piecewise-constant networks of a batch of events.

    Row b's segment s ends at ``end[b, s]`` and sees the reduced matrix
    ``mats[idx[b, s]]``; ``count[b]`` segments are used (the rest is padding).
    """

    def __init__(self, system: System, events: tuple[Disturbance, ...], t_end: float,
                 shared_breaks: bool = False):
        union = sorted({b for ev in events for b in ev.breakpoints() if b < t_end} | {t_end})
        self.mats: list[np.ndarray] = []
        ids: dict[int, int] = {}
        per_row = [union if shared_breaks else sorted({b for b in ev.breakpoints() if b < t_end} | {t_end})
                   for ev in events]
        width = max(len(r) for r in per_row)
        self.end = np.full((len(events), width), t_end)
        self.idx = np.zeros((len(events), width), dtype=np.int64)
        self.count = np.array([len(r) for r in per_row], dtype=np.int64)
        for b, (ev, ends) in enumerate(zip(events, per_row)):
            t_start = 0.0
            for s, t_stop in enumerate(ends):
                Y = system.network_at(ev, 0.5 * (t_start + t_stop))
                if id(Y) not in ids:
                    ids[id(Y)] = len(self.mats)
                    self.mats.append(Y)
                self.end[b, s], self.idx[b, s] = t_stop, ids[id(Y)]
                t_start = t_stop


def _empty_record(B: int, n_t: int, system: System, full: bool) -> dict[str, np.ndarray]:
    rec = {"dw_sg": np.empty((B, n_t, system.n_sg)), "dw_gfm": np.empty((B, n_t, system.n_gfm))}
    if full:
        for name in ("P_gfm", "Q_gfm", "V_gfm"):
            rec[name] = np.empty((B, n_t, system.n_gfm))
        rec["n_limited"] = np.empty((B, n_t))
    return rec


#: The REGFM_A1 scalars ``simulate(gfm=...)`` sets per row (each leaves the equilibrium where
#: it is), and whether zero is allowed (else the value must be positive).
_ROW_SCALAR_ZERO_OK = {"mq": False, "TPf": False, "TQf": False, "TVf": False, "kpv": True, "kiv": True,
                       "kppmax": True, "kipmax": True, "kpqmax": True, "kiqmax": True}
#: Each per-row scalar's index in the packed scalar vector (:data:`gfm_env.devices.SCALARS`),
#: its least value and whether that value is allowed.
ROW_SCALARS: dict[str, tuple[int, float, bool]] = {
    name: (SCALARS.index(name), 0.0, zero_ok) for name, zero_ok in _ROW_SCALAR_ZERO_OK.items()}


def _row_scalars(overrides: dict[str, float | np.ndarray], B: int, engine: str) -> dict[int, np.ndarray]:
    """The per-row scalar overrides as {index: (B,) values}, checked."""
    out = {}
    for name, value in overrides.items():
        if name not in ROW_SCALARS:
            raise ValueError(f"gfm: {name!r} is not a per-row REGFM_A1 scalar; those are {sorted(ROW_SCALARS)}")
        if engine != "numba":
            raise ValueError(f"gfm: per-row {name} needs engine='numba' (the numpy engine takes the configuration's)")
        index, least, zero_ok = ROW_SCALARS[name]
        arr = np.asarray(value, dtype=float)
        arr = np.full(B, float(arr)) if arr.ndim == 0 else arr
        if arr.shape != (B,):
            raise ValueError(f"gfm: {name} must be a scalar or one value per row ({B}), got shape {np.shape(value)}")
        ok = np.isfinite(arr) & ((arr >= least) if zero_ok else (arr > least))
        if not np.all(ok):
            hint = " (typical 0.01-0.1)" if name == "mq" else ""
            raise ValueError(f"{name} must be finite and {'>=' if zero_ok else '>'} {least:g}{hint}; got "
                             f"{arr[~ok][:5]}")
        out[index] = arr
    return out


def _run_numba(system: System, events: tuple[Disturbance, ...], mp: np.ndarray, t_out: np.ndarray,
               rtol: float, atol: float, fixed_step: float | None, full: bool, rows: dict[int, np.ndarray] | None = None
               ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, SolverStats]:
    """Per-row compiled integration (rows in parallel, each on its own breakpoints; ``rows``
    replace the configuration's scalar parameters, by index, per row)."""
    ensure_compiled()
    B, n_t = len(mp), len(t_out)
    seg = _Segments(system, events, float(t_out[-1]))
    o_sg = np.empty((B, n_t, system.n_sg))
    o_g = np.empty((B, n_t, system.n_gfm))
    o_net = np.empty((B, N_RECORD_NET, n_t if full else 1, system.n_gfm))
    counters = np.zeros((B, 3), dtype=np.int64)
    t_fail = np.full(B, np.inf)
    x0 = np.ascontiguousarray(np.repeat(system.x0[None, :], B, axis=0))
    sgp, gp, sc = system.params
    sc_rows = np.ascontiguousarray(np.repeat(sc[None, :], B, axis=0))
    for index, values in (rows or {}).items():
        sc_rows[:, index] = values
    batch = Batch(mp, sgp, gp, sc_rows, np.ascontiguousarray(np.stack(seg.mats)), OMEGA_LIMIT, ANGLE_LIMIT)
    integrate_batch(x0, seg.idx, seg.end, seg.count, t_out, rtol, atol, -1.0 if fixed_step is None else fixed_step,
                    full, batch, Record(o_sg, o_g, o_net), counters, t_fail)
    rec = {"dw_sg": o_sg, "dw_gfm": o_g}
    if full:
        rec.update(P_gfm=o_net[:, 0], Q_gfm=o_net[:, 1], V_gfm=o_net[:, 2], n_limited=o_net[:, 3].sum(axis=-1))
    tot = counters.sum(axis=0)
    stats = SolverStats(n_steps=int(tot[0]), n_rejected=int(tot[1]), n_fev=int(tot[2]))
    return rec, np.isinf(t_fail), t_fail, stats


def _run_numpy(system: System, events: tuple[Disturbance, ...], mp: np.ndarray, t_out: np.ndarray,
               rtol: float, atol: float, fixed_step: float | None, full: bool
               ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, SolverStats]:
    """Second engine: numpy Dormand-Prince with one step shared by the batch, on the same
    compiled right-hand side (each row's limiter modes from its own state)."""
    B = len(mp)
    seg = _Segments(system, events, float(t_out[-1]), shared_breaks=True)
    mats, seg_idx, seg_end = seg.mats, seg.idx, seg.end[0]
    rec = _empty_record(B, len(t_out), system, full)
    state = SolverState(t=0.0, y=np.repeat(system.x0[None, :], B, axis=0), alive=np.ones(B, bool),
                        t_fail=np.full(B, np.inf), h=1e-3)
    stats = SolverStats()
    for s, t_stop in enumerate(seg_end):
        ids = seg_idx[:, s]
        Y = mats[ids[0]] if np.all(ids == ids[0]) else np.stack([mats[i] for i in ids])

        def is_bad(y: np.ndarray) -> np.ndarray:
            return system.is_bad(y)

        def rhs(t: float, y: np.ndarray, Y: np.ndarray = Y) -> np.ndarray:
            return system.derivatives(y, Y, mp)

        def out(k: int, y: np.ndarray, Y: np.ndarray = Y) -> None:
            rec["dw_sg"][:, k] = system.split(y)[0][:, 1]
            rec["dw_gfm"][:, k] = system.gfm_omega(y, mp)
            if full:
                net = system.network(y, Y, mp)
                rec["P_gfm"][:, k], rec["Q_gfm"][:, k], rec["V_gfm"][:, k] = net["P"], net["Q"], net["Vt"]
                rec["n_limited"][:, k] = net["limited"].sum(axis=1)

        with np.errstate(all="ignore"):
            state = dopri5_segment(rhs, state, float(t_stop), t_out, out, rtol=rtol, atol=atol,
                                   fixed_step=fixed_step, is_bad=is_bad, stats=stats)
    return rec, state.alive, state.t_fail, stats
