"""Simulator: the 68-bus system with 35 REGFM_A1 GFMs, batched over events.

:class:`System` holds what is built once per topology and model configuration: the
power flow, the devices at equilibrium, and a cache of reduced network matrices (one per
network configuration a disturbance creates). :func:`simulate` integrates B events in one
array call, each row with its own droop gain(s) and disturbance, and returns a
:class:`Trajectory`.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from gfm_env.case68 import F_NOM_HZ, Case, load_case68
from gfm_env.devices import GFM_STATES, REGFMA1, ClassicalGenerator, ModelConfig
from gfm_env.integrate import SolverState, SolverStats, dopri5_segment
from gfm_env.network import PowerFlow, build_ybus, is_connected, kron_reduce, newton_power_flow
from gfm_env.scenarios import TOPOLOGIES, Disturbance, check_topology, default_disturbance

logger = logging.getLogger(__name__)

#: A row is declared unstable when any SG speed deviation exceeds this [pu] ...
OMEGA_LIMIT = 0.05
#: ... or any source angle leaves the SG centre-of-inertia angle by more than this [rad].
ANGLE_LIMIT = 2.0 * np.pi


class System:
    """The 68-bus system in one topology, initialised at equilibrium.

    Args:
        topology: ``"S1"``..``"S4"`` (branches out before the event, see
            :data:`gfm_env.scenarios.TOPOLOGIES`).
        config: Model configuration (GFM parameters, sizing, SG inertia scaling).
        case: The case tables (default: the packaged 68-bus case).

    Attributes:
        pf: Power flow the dynamic model starts from.
        sg: Classical generators.
        gfm: REGFM_A1 inverters (one per load bus, :attr:`gfm_buses`).
        x0: Equilibrium state, shape (n_states,).
    """

    def __init__(self, topology: str = "S1", config: ModelConfig | None = None, case: Case | None = None):
        self.topology = check_topology(topology)
        self.config = config if config is not None else ModelConfig()
        self.case = case if case is not None else load_case68()
        c, cfg = self.case, self.config
        self.out_branches = tuple(c.branch_index(b) for b in TOPOLOGIES[topology])
        self.gfm_buses = c.load_buses
        self.gen_rows = np.array([c.bus_index[b] for b in c.gen_bus])
        self.gfm_rows = np.array([c.bus_index[b] for b in self.gfm_buses])
        self.Y_bus = build_ybus(c, self.out_branches)

        rating = cfg.sizing.rating_factor * np.abs(c.p_load + 1j * c.q_load)[self.gfm_rows]
        p_gfm = cfg.sizing.dispatch * rating
        self.pf = self._power_flow(p_gfm)
        V = self.pf.V
        self.Y_load = (c.p_load - 1j * c.q_load) / np.abs(V) ** 2
        self.sg, x_sg = ClassicalGenerator.init(
            H=cfg.inertia_scale * c.H, D=cfg.damping_scale * c.D, xd_p=c.xd_p,
            V=V[self.gen_rows], S=self.pf.S_inj[self.gen_rows],
        )
        self.gfm, x_gfm = REGFMA1.init(cfg.gfm, rating, V[self.gfm_rows], p_gfm + 0j)
        self.mp_default = np.broadcast_to(np.asarray(cfg.gfm.mp, float), (self.n_gfm,)).copy()
        self.x0 = np.concatenate([x_sg.ravel(), x_gfm.ravel()])
        self._yred_cache: dict[tuple, np.ndarray] = {}
        self._validated: set[Disturbance] = set()

    # -- sizes and layout --------------------------------------------------------------
    @property
    def n_sg(self) -> int:
        return self.sg.n

    @property
    def n_gfm(self) -> int:
        return len(self.gfm_buses)

    @property
    def n_states(self) -> int:
        return 2 * self.n_sg + len(GFM_STATES) * self.n_gfm

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Views of a (B, n_states) array as SG (B, 2, n_sg) and GFM (B, 9, n_gfm) blocks."""
        B = x.shape[0]
        k = 2 * self.n_sg
        return x[:, :k].reshape(B, 2, self.n_sg), x[:, k:].reshape(B, len(GFM_STATES), self.n_gfm)

    # -- power flow and network --------------------------------------------------------
    def _power_flow(self, p_gfm: np.ndarray) -> PowerFlow:
        c = self.case
        pg_bus = np.zeros(c.n_bus)
        pg_bus[self.gen_rows] = c.pg
        p_spec = pg_bus - c.p_load
        q_spec = -c.q_load.copy()
        if p_gfm.sum() > 0 and self.config.sizing.rebalance_sg:
            base = newton_power_flow(self.Y_bus, c.bus_type, c.v_set, p_spec, q_spec)
            total_sg = base.S_inj.real[self.gen_rows].sum()
            p_spec[self.gen_rows] *= 1.0 - p_gfm.sum() / total_sg
        p_spec[self.gfm_rows] += p_gfm
        return newton_power_flow(self.Y_bus, c.bus_type, c.v_set, p_spec, q_spec)

    def validate(self, disturbance: Disturbance) -> None:
        """Raise ValueError if the event names an unknown bus or branch, makes a load
        negative, trips a branch that is already out, or islands the network."""
        if not isinstance(disturbance, Disturbance):
            raise ValueError(f"disturbance must be a Disturbance, got {type(disturbance).__name__}")
        if disturbance in self._validated:
            return
        for ld in disturbance.loads:
            ld.delta_pq(self.case)
        trips = [self.case.branch_index(tr.branch) for tr in disturbance.trips]
        already = set(trips) & set(self.out_branches)
        if already:
            names = [self.case.branch_ids[k] for k in already]
            raise ValueError(f"LineTrip branch {names} is already out in topology {self.topology}")
        if not is_connected(self.case, list(self.out_branches) + trips):
            names = [tr.branch for tr in disturbance.trips]
            raise ValueError(f"LineTrip branches {names} island the network in topology {self.topology}")
        self._validated.add(disturbance)

    def network_at(self, disturbance: Disturbance | None, t: float) -> np.ndarray:
        """Reduced admittance matrix (n_src, n_src) seen at time ``t`` of an event [pu].

        Source order: the 16 SG internal nodes, then the 35 GFM internal nodes.
        """
        trips, dY = self._configuration(disturbance, t)
        key = (trips, dY.tobytes())
        Y = self._yred_cache.get(key)
        if Y is None:
            Y = self._reduce(trips, dY)[0]
            Y.flags.writeable = False
            self._yred_cache[key] = Y
        return Y

    def _configuration(self, disturbance: Disturbance | None, t: float) -> tuple[tuple[int, ...], np.ndarray]:
        """Branches tripped and load admittance added by an event at time ``t``."""
        trips: tuple[int, ...] = ()
        dY = np.zeros(self.case.n_bus, dtype=complex)
        if disturbance is not None:
            trips = tuple(sorted(self.case.branch_index(tr.branch) for tr in disturbance.trips if tr.t <= t))
            absV2 = np.abs(self.pf.V) ** 2
            for ld in disturbance.loads:
                if ld.active(t):
                    dP, dQ = ld.delta_pq(self.case)
                    dY += (dP - 1j * dQ) / absV2
        return trips, dY

    def _reduce(self, trips: tuple[int, ...], dY: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = self.case
        Ybus = build_ybus(c, self.out_branches + trips) if trips else self.Y_bus
        n_b, n_s = c.n_bus, self.n_sg + self.n_gfm
        Y = np.zeros((n_b + n_s, n_b + n_s), dtype=complex)
        Y[:n_b, :n_b] = Ybus + np.diag(self.Y_load + dY)
        y_src = np.concatenate([1.0 / (1j * c.xd_p), 1.0 / self.gfm.Z])
        term = np.concatenate([self.gen_rows, self.gfm_rows])
        internal = n_b + np.arange(n_s)
        np.add.at(Y, (term, term), y_src)
        Y[internal, internal] += y_src
        Y[internal, term] -= y_src
        Y[term, internal] -= y_src
        return kron_reduce(Y, internal)

    def full_network_solve(self, E_src: np.ndarray, disturbance: Disturbance | None = None,
                           t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Source currents and bus voltages from the unreduced network (for checks).

        Args:
            E_src: Complex internal voltages of the 51 sources [pu].

        Returns:
            ``(I_src, V_bus)`` [pu].
        """
        trips, dY = self._configuration(disturbance, t)
        c = self.case
        Ybus = build_ybus(c, self.out_branches + trips) + np.diag(self.Y_load + dY)
        y_src = np.concatenate([1.0 / (1j * c.xd_p), 1.0 / self.gfm.Z])
        term = np.concatenate([self.gen_rows, self.gfm_rows])
        A = Ybus.copy()
        np.add.at(A, (term, term), y_src)
        inj = np.zeros(c.n_bus, dtype=complex)
        np.add.at(inj, term, y_src * E_src)
        V = np.linalg.solve(A, inj)
        return y_src * (E_src - V[term]), V

    # -- dynamics ----------------------------------------------------------------------
    def network(self, x: np.ndarray, Y: np.ndarray) -> dict[str, np.ndarray]:
        """Algebraic network solution for states ``x`` (B, n_states).

        Args:
            x: States.
            Y: Reduced admittance, (n_src, n_src) shared or (B, n_src, n_src) per row.

        Returns:
            Dict with ``Pe_sg`` [pu sys], ``P``, ``Q`` [pu inverter base], ``Vt`` [pu]
            (GFM terminal magnitude), ``I_gfm`` [pu sys] and ``limited`` (bool mask).
        """
        xs, xg = self.split(x)
        n_sg = self.n_sg
        E = np.concatenate([self.sg.emf(xs), self.gfm.emf(xg)], axis=1)
        I = _apply(E, Y)
        limited = np.zeros(I[:, n_sg:].shape, dtype=bool)
        if self.gfm.p.current_limiter:
            I, E, limited = self._current_limit(E, I, Y)
        E_g, I_g = E[:, n_sg:], I[:, n_sg:]
        Vt = E_g - self.gfm.Z * I_g
        S = Vt * np.conj(I_g) / self.gfm.S
        Pe_sg = (E[:, :n_sg] * np.conj(I[:, :n_sg])).real
        return {"Pe_sg": Pe_sg, "P": S.real, "Q": S.imag, "Vt": np.abs(Vt), "I_gfm": I_g, "limited": limited}

    def _current_limit(self, E: np.ndarray, I: np.ndarray, Y: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Re-solve rows where a GFM exceeds Imax with those GFMs as current sources.

        A limited unit injects Imax at the angle its current had when it crossed the
        limit. It is represented by the virtual EMF that drives exactly that current, so
        the other units' currents and all voltages follow from the same reduced matrix.
        Units pushed over the limit by the re-solve join the set (a few passes at most).
        """
        n_sg = self.n_sg
        imax = self.gfm.Imax_sys
        over = np.abs(I[:, n_sg:]) > imax
        rows = np.flatnonzero(over.any(axis=1))
        limited = np.zeros(over.shape, dtype=bool)
        if len(rows) == 0:
            return I, E, limited
        E, I = E.copy(), I.copy()
        Er, Ir = E[rows], I[rows]
        Yr = Y if Y.ndim == 2 else Y[rows]
        L = over[rows]
        I_lim = np.where(L, Ir[:, n_sg:] / np.maximum(np.abs(Ir[:, n_sg:]), 1e-300) * imax, 0.0)
        Ygg = Yr[..., n_sg:, n_sg:]
        Ygs = Yr[..., n_sg:, :n_sg]
        eye = np.eye(self.n_gfm)
        for _ in range(self.n_gfm):
            M = np.where(L[:, :, None], Ygg, eye)
            rhs_lim = I_lim - (Ygs @ Er[:, :n_sg, None])[..., 0] if Y.ndim == 3 else I_lim - Er[:, :n_sg] @ Ygs.T
            rhs = np.where(L, rhs_lim, Er[:, n_sg:])
            Er = Er.copy()
            Er[:, n_sg:] = np.linalg.solve(M, rhs[..., None])[..., 0]
            Ir = _apply(Er, Yr)
            new = ~L & (np.abs(Ir[:, n_sg:]) > imax * (1 + 1e-9))
            if not new.any():
                break
            I_lim = np.where(new, Ir[:, n_sg:] / np.abs(np.where(new, Ir[:, n_sg:], 1.0)) * imax, I_lim)
            L = L | new
        E[rows], I[rows] = Er, Ir
        limited[rows] = L
        return I, E, limited

    def derivatives(self, x: np.ndarray, Y: np.ndarray, mp: np.ndarray) -> np.ndarray:
        """dx/dt for a batch of states (B, n_states) given the network and gains (B, n_gfm)."""
        net = self.network(x, Y)
        dx = np.empty_like(x)
        xs, xg = self.split(x)
        ds, dg = self.split(dx)
        self.sg.derivatives(xs, net["Pe_sg"], ds)
        self.gfm.derivatives(xg, net["P"], net["Q"], net["Vt"], mp, dg)
        return dx

    def is_bad(self, x: np.ndarray) -> np.ndarray:
        """Rows that have lost synchronism: SG speed or source angle runaway."""
        xs, xg = self.split(x)
        M = self.sg.M
        delta_coi = (xs[:, 0] @ M) / M.sum()
        runaway = np.abs(xs[:, 1]).max(axis=1) > OMEGA_LIMIT
        runaway |= np.abs(xs[:, 0] - delta_coi[:, None]).max(axis=1) > ANGLE_LIMIT
        runaway |= np.abs(xg[:, 0] - delta_coi[:, None]).max(axis=1) > ANGLE_LIMIT
        return runaway


def _apply(E: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """I = Y E for each row (Y is symmetric: no phase shifters)."""
    if Y.ndim == 2:
        return E @ Y
    return np.einsum("bij,bj->bi", Y, E)


@functools.lru_cache(maxsize=32)
def get_system(topology: str = "S1", config: ModelConfig | None = None) -> System:
    """A cached :class:`System` per (topology, config); build cost ~10 ms otherwise."""
    return System(topology, config)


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
            keep frequencies within ~5e-7 pu of a 1e-10 reference (``scripts/bench_sim.py``).
        fixed_step: Fixed integration step [s] instead of adaptive stepping.
        record: ``"frequency"`` (frequencies only) or ``"full"`` (also GFM P, Q, V).
        engine: ``"numba"``: compiled, each row with its own adaptive step (fast; a
            batch row equals its single run exactly); ``"numpy"``: the vectorised
            reference devices with one step size shared by the batch.

    Returns:
        The trajectory. Divergence never raises: the row gets ``stable=False``.

    Raises:
        ValueError: Bad window, sampling, tolerance, gain or disturbance.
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
    n_t = int(round(t_end / dt_out)) + 1
    t_out = np.linspace(0.0, (n_t - 1) * dt_out, n_t)
    run = _run_numba if engine == "numba" else _run_numpy
    rec, alive, t_fail, stats = run(system, events, mp_arr, t_out, rtol, atol, fixed_step, record == "full")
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


def _run_numba(system: System, events: tuple[Disturbance, ...], mp: np.ndarray, t_out: np.ndarray,
               rtol: float, atol: float, fixed_step: float | None, full: bool
               ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, SolverStats]:
    """Per-row compiled integration (rows in parallel, each on its own breakpoints)."""
    from gfm_env import kernel

    B, n_t = len(mp), len(t_out)
    seg = _Segments(system, events, float(t_out[-1]))
    sgp, gp, sc = kernel.pack_params(system, OMEGA_LIMIT, ANGLE_LIMIT)
    o_sg = np.empty((B, n_t, system.n_sg))
    o_g = np.empty((B, n_t, system.n_gfm))
    o_net = np.empty((B, 4, n_t if full else 1, system.n_gfm))
    counters = np.zeros((B, 3), dtype=np.int64)
    t_fail = np.full(B, np.inf)
    x0 = np.ascontiguousarray(np.repeat(system.x0[None, :], B, axis=0))
    kernel.integrate_batch(x0, np.ascontiguousarray(np.stack(seg.mats)), seg.idx, seg.end, seg.count,
                           mp, sgp, gp, sc,
                           t_out, rtol, atol, -1.0 if fixed_step is None else fixed_step, full,
                           o_sg, o_g, o_net, counters, t_fail)
    rec = {"dw_sg": o_sg, "dw_gfm": o_g}
    if full:
        rec.update(P_gfm=o_net[:, 0], Q_gfm=o_net[:, 1], V_gfm=o_net[:, 2], n_limited=o_net[:, 3].sum(axis=-1))
    tot = counters.sum(axis=0)
    stats = SolverStats(n_steps=int(tot[0]), n_rejected=int(tot[1]), n_fev=int(tot[2]))
    return rec, np.isinf(t_fail), t_fail, stats


def _run_numpy(system: System, events: tuple[Disturbance, ...], mp: np.ndarray, t_out: np.ndarray,
               rtol: float, atol: float, fixed_step: float | None, full: bool
               ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, SolverStats]:
    """Reference engine: the numpy devices with one shared adaptive step for the batch."""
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

        def rhs(t: float, y: np.ndarray, Y: np.ndarray = Y) -> np.ndarray:
            return system.derivatives(y, Y, mp)

        def out(k: int, y: np.ndarray, Y: np.ndarray = Y) -> None:
            xs, xg = system.split(y)
            rec["dw_sg"][:, k] = xs[:, 1]
            rec["dw_gfm"][:, k] = system.gfm.omega(xg, mp)
            if full:
                net = system.network(y, Y)
                rec["P_gfm"][:, k], rec["Q_gfm"][:, k], rec["V_gfm"][:, k] = net["P"], net["Q"], net["Vt"]
                rec["n_limited"][:, k] = net["limited"].sum(axis=1)

        with np.errstate(all="ignore"):
            state = dopri5_segment(rhs, state, float(t_stop), t_out, out, rtol=rtol, atol=atol,
                                   fixed_step=fixed_step, is_bad=system.is_bad, stats=stats)
    return rec, state.alive, state.t_fail, stats
