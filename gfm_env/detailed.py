"""A reference integrator for detailed machines: a RAW + DYR case, its machines' DYR models,
an algebraic network, SciPy's integrator.

The machines are packed and wired exactly as the batched engine packs them
(:class:`gfm_env.machines.DetailedGenerators`, :func:`gfm_env.machines.machine_derivatives`):
what differs is the network (the full bus admittance solved at each call, not Kron-reduced),
the absence of GFMs and the integrator (SciPy's, to tight tolerances, one case at a time). So
the golden tests (``tests/test_detailed.py``, PSS/E's own traces) and the ANDES cross-checks
check the engine's own machine code, and ``tests/test_detailed_engine.py`` its reduction and
solver against this.

The network: every machine is a source (its sub-transient EMF, GENCLS's EMF) behind
R + jX''d (ZSORCE's R, the model's X''d; GENCLS: ZSORCE), every load a constant admittance
from the power flow (PSS/E's converted loads), so the bus voltages solve one linear system
per derivative call. The machines' states start at the equilibrium of the power flow, so a
run without an event stays where it starts (``tests/test_detailed.py`` checks it).

Conventions: machine quantities on the machine base MBASE, the network on the system base;
the dq frame of a machine has d as the real axis and leads the network frame by
delta - pi/2 (PSS/E's and PowerSimulationsDynamics'); rotor angles in radians.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from gfm_env import machines as m
from gfm_env.grid import base_power_flow, psse_case
from gfm_env.network import build_ybus
from gfm_env.psse import DyrRecord, PsseError, read_dyr, read_raw

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Unit:
    """One machine with its controls (the models read from its DYR records)."""

    bus: int
    id: str
    row: int  # the bus's row in the network
    mbase: float
    r: float
    machine: m.Machine
    exciter: m.Control | None = None
    governor: m.Control | None = None
    stabiliser: m.Control | None = None

    @property
    def name(self) -> str:
        return f"{self.machine.MODEL} at bus {self.bus} id {self.id!r}"


class DetailedCase:
    """A RAW + DYR case with its machines' detailed models, ready to integrate.

    Args:
        raw, dyr: The PSS/E files.
        strict: A DYR record we do not model is an error (:class:`~gfm_env.psse.PsseError`);
            without it, one warning per record says it is ignored.
        swing: ``"psse"`` (PSS/E's swing equation, power over speed: the golden traces') or
            ``"andes"`` (ANDES's, torque taken as power: its cross-checks), :func:`gfm_env.machines.shaft`.

    Raises:
        PsseError: the reader's errors (a machine without a machine record among them), and
            under ``strict`` a record we do not model.
        ModelError: a record whose numbers its model cannot take (names the record and field).
    """

    def __init__(self, raw: Path | str, dyr: Path | str, strict: bool = False, swing: str = "psse"):
        if swing not in m.SWINGS:
            raise ValueError(f"swing must be one of {', '.join(map(repr, m.SWINGS))}, got {swing!r}")
        self.swing = m.SWINGS[swing]
        self.raw_path, self.dyr_path = Path(raw), Path(dyr)
        raw_rec = read_raw(raw)
        records = read_dyr(dyr)
        self.case, _ = psse_case(raw_rec, records, notices=logging.DEBUG)
        self.sbase, self.wb = raw_rec.sbase, 2.0 * math.pi * raw_rec.frequency
        self.gens = [g for g in raw_rec.generators if g.status]
        self.records = records
        in_service = {(g.bus, g.id) for g in self.gens}
        for rec in records:
            if (rec.bus, rec.id) not in in_service:
                self._unmodelled(rec, strict, "names no generator in service of the RAW")
        self.out: tuple[int, ...] = ()
        self._initialise(strict)

    @staticmethod
    def _unmodelled(rec: DyrRecord, strict: bool, why: str = "is not modelled") -> None:
        message = f"{rec.where()}: {rec.model} {why}; ignored (its machine keeps constant field voltage and " \
                  "mechanical power where it was an exciter or a governor)"
        if strict:
            raise PsseError(rec.path, rec.line, f"{rec.model} at bus {rec.bus} id {rec.id!r} {why} (strict)")
        logger.warning(message)

    # -- the network --------------------------------------------------------------------------------
    def _y_network(self) -> np.ndarray:
        """The bus admittance with the loads as admittances and the sources' admittances."""
        Y = build_ybus(self.case, self.out).copy()
        Y[np.diag_indices_from(Y)] += self.y_load
        np.add.at(Y, (self.rows, self.rows), self.y_src)
        return Y

    def set_out(self, branches: Sequence[int]) -> None:
        """Take the branch rows ``branches`` out of service (from now on)."""
        self.out = tuple(branches)
        self._lu = np.linalg.inv(self._y_network())

    def branch(self, a: int, b: int, ckt: str = "1") -> int:
        """The branch row between buses ``a`` and ``b`` with circuit ``ckt``."""
        c = self.case
        for k in range(len(c.f_bus)):
            if {int(c.f_bus[k]), int(c.t_bus[k])} == {a, b} and (c.ckt is None or c.ckt[k].strip() == ckt):
                return k
        raise ValueError(f"no branch {a}-{b} circuit {ckt!r} in {self.raw_path}")

    def flow(self, v: np.ndarray, a: int, b: int, ckt: str = "1") -> np.ndarray:
        """The complex power [MVA] into the branch ``a``-``b`` (circuit ``ckt``) at bus ``a``,
        for bus voltages ``v`` (shape (..., n_bus), as :meth:`simulate` returns them)."""
        c, k = self.case, self.branch(a, b, ckt)
        ia, ib = c.bus_index[a], c.bus_index[b]
        y, half = 1.0 / (c.r[k] + 1j * c.x[k]), 0.5j * c.b[k]
        tap = c.tap[k]
        va, vb = v[..., ia], v[..., ib]
        if int(c.f_bus[k]) == a:
            i = (va / tap - vb) * y / tap + half * va / tap**2
        else:
            i = (va - vb / tap) * y + half * va
        return va * np.conj(i) * self.sbase

    def bus_voltages(self, x: np.ndarray) -> np.ndarray:
        return self._solve(x)[2]

    def _solve(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The sources' EMFs and currents (system base) and the bus voltages at state ``x``."""
        E = np.empty(len(self.units) * 2)
        Er, Ei = E[:len(self.units)], E[len(self.units):]
        m.detailed_emfs(x, self.sgp, Er, Ei)
        e = Er + 1j * Ei
        inj = np.zeros(self.case.n_bus, dtype=complex)
        np.add.at(inj, self.rows, self.y_src * e)
        V = self._lu @ inj
        return e, self.y_src * (e - V[self.rows]), V

    # -- initialisation -----------------------------------------------------------------------------
    def _initialise(self, strict: bool) -> None:
        """The machines at the power flow's equilibrium, as the batched engine packs them
        (:class:`gfm_env.machines.DetailedGenerators`; no GFM blocks: the further states
        follow the machines' delta and speed deviation)."""
        c = self.case
        V = base_power_flow(c, str(self.raw_path))
        self.v0 = V
        self.y_load = np.conj(c.p_load + 1j * c.q_load) / np.abs(V) ** 2
        rows = np.array([c.bus_index[g.bus] for g in self.gens])
        s_bus = V * np.conj(build_ybus(c) @ V) + (c.p_load + 1j * c.q_load)  # generation per bus
        pg_bus = np.zeros(c.n_bus)
        np.add.at(pg_bus, rows, c.pg)
        n_at = np.bincount(rows, minlength=c.n_bus)
        share = np.where(pg_bus[rows] != 0, c.pg / np.where(pg_bus[rows] != 0, pg_bus[rows], 1.0), 1.0 / n_at[rows])
        ns = len(self.gens)
        gens = m.DetailedGenerators.from_records(
            self.records, c.gen_bus, c.gen_id, c.gen_mva, c.xd_p, self.sbase, V[rows], s_bus[rows] * share, 2 * ns,
            self.wb, ra=np.array([g.zr for g in self.gens]), swing=self.swing)
        for rec in gens.unmodelled:
            self._unmodelled(rec, strict)
        self.units = [Unit(g.bus, g.id, int(row), g.mbase, g.zr, *models)
                      for g, row, models in zip(self.gens, rows, gens.units)]
        self.rows, self.sgp = rows, gens.sgp
        self.y_src = 1.0 / gens.source_reactance()
        self.x0 = np.concatenate([gens.x_sg.ravel(), gens.x_extra])
        # The states the models use: the engine's blocks are sized for the largest model of each
        # kind, and integrating the unused (constant) ones would loosen the error norm.
        used = [np.arange(2 * ns)]
        for k, (machine, *controls) in enumerate(gens.units):
            base = 2 * ns + k * m.N_EXTRA
            used.append(base + m.X_MACHINE + np.arange(len(machine.STATES) - 2))
            for ctrl, first in zip(controls, (m.X_EXCITER, m.X_GOVERNOR, m.X_STABILISER)):
                if ctrl is not None:
                    used.append(base + first + np.arange(ctrl.N_STATES))
        self.used = np.concatenate(used)
        self.set_out(())

    # -- dynamics ----------------------------------------------------------------------------------
    def rhs(self, t: float, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """dx/dt at ``x``: the engine's compiled machine equations
        (:func:`gfm_env.machines.machine_derivatives`) on this network; ``out`` (ns, 2), if
        given, receives each machine's Efd and Pm."""
        e, i, _ = self._solve(x)
        dx = np.empty_like(x)
        m.machine_derivatives(x, self.sgp, np.ascontiguousarray(e.real), np.ascontiguousarray(e.imag),
                              np.ascontiguousarray(i.real), np.ascontiguousarray(i.imag), self.wb, dx,
                              np.empty((0, 2)) if out is None else out)
        return dx

    def _full(self, y: np.ndarray) -> np.ndarray:
        x = self.x0.copy()
        x[self.used] = y
        return x

    def _rhs_used(self, t: float, y: np.ndarray) -> np.ndarray:
        return self.rhs(t, self._full(y))[self.used]

    def _modified_euler(self, x: np.ndarray, a: float, b: float, dt: float, pts: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
        """Heun's method (PSS/E's modified Euler) with step ``dt`` from ``a`` to ``b``: the
        states at ``pts`` (which lie on the steps) and at ``b``."""
        n = int(round((b - a) / dt))
        out, t = [], a
        for k in range(n + 1):
            if len(out) < len(pts) and abs(t - pts[len(out)]) < dt / 2:
                out.append(x.copy())
            if k == n:
                break
            f0 = self._rhs_used(t, x)
            x1 = x + dt * f0
            x = x + 0.5 * dt * (f0 + self._rhs_used(t + dt, x1))
            t = a + (k + 1) * dt
        return np.array(out), x

    def simulate(self, t_end: float, events: Sequence[tuple[float, Sequence[int]]] = (), dt: float = 0.005,
                 rtol: float = 1e-9, atol: float = 1e-10, method: str = "DOP853") -> dict[str, np.ndarray]:
        """Integrate from the equilibrium to ``t_end``; ``events``: (time, branch rows out from then).

        Returns samples every ``dt``: ``t``, per unit ``delta`` [rad] and ``omega`` [pu], per bus
        ``v`` (complex [pu]), per unit ``efd`` and ``pm`` [pu machine base], and ``x``.
        """
        self.set_out(())
        x = self.x0.copy()
        t_grid = np.round(np.arange(0.0, t_end + dt / 2, dt), 12)
        edges = [0.0, *[t for t, _ in events], t_end]
        outs = [(), *[tuple(o) for _, o in events]]
        xs = []
        for k in range(len(edges) - 1):
            a, b = edges[k], edges[k + 1]
            self.set_out(outs[k])
            pts = t_grid[(t_grid >= a) & (t_grid < b)] if k < len(edges) - 2 else t_grid[t_grid >= a]
            if method == "psse":  # PSS/E's own: modified Euler, fixed step dt, samples at the steps
                block, y = self._modified_euler(x[self.used], a, b, dt, pts)
            else:
                sol = solve_ivp(self._rhs_used, (a, b), x[self.used], method=method, rtol=rtol, atol=atol, t_eval=pts,
                                dense_output=True)
                if not sol.success:
                    raise RuntimeError(f"integration failed at t = {sol.t[-1]:.4f} s: {sol.message}")
                block, y = sol.y.T, sol.sol(b)
            full = np.repeat(self.x0[None], len(block), axis=0)
            full[:, self.used] = block
            xs.append((outs[k], full))
            x = self._full(y)
        ns = len(self.units)
        samples, voltages, outputs = [], [], []
        for out, block in xs:
            self.set_out(out)
            for xk in block:
                voltages.append(self.bus_voltages(xk))
                outputs.append(np.empty((ns, 2)))
                self.rhs(0.0, xk, outputs[-1])
                samples.append(xk)
        self.set_out(())
        X, Y = np.array(samples), np.array(outputs)
        return {"t": t_grid, "x": X, "v": np.array(voltages), "delta": X[:, :ns], "omega": 1.0 + X[:, ns:2 * ns],
                "efd": Y[:, :, 0], "pm": Y[:, :, 1]}
