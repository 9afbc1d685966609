"""A reference integrator for detailed machines: a RAW + DYR case, its machines' DYR models,
an algebraic network, SciPy's integrator.

The models are :mod:`gfm_env.machines`' compiled equations; this module wires them to a
network and integrates them to tight tolerances, one case at a time. It is what the golden
tests (``tests/test_detailed.py``, PSS/E's own traces) and the ANDES cross-checks run; it is
not the batched engine (:mod:`gfm_env.solver`), which still integrates classical machines.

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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from gfm_env import machines as m
from gfm_env.grid import base_power_flow, psse_case
from gfm_env.network import build_ybus
from gfm_env.psse import DyrRecord, PsseError, read_dyr, read_raw

logger = logging.getLogger(__name__)


@dataclass
class Unit:
    """One machine with its controls: models, packed parameters, its slice of the state."""

    bus: int
    id: str
    row: int  # the bus's row in the network
    mbase: float
    r: float
    machine: m.Machine
    p: np.ndarray = field(default_factory=lambda: np.zeros(0))
    exciter: m.Control | None = None
    governor: m.Control | None = None
    stabiliser: m.Control | None = None
    p_exciter: np.ndarray = field(default_factory=lambda: np.zeros(0))
    p_governor: np.ndarray = field(default_factory=lambda: np.zeros(0))
    p_stabiliser: np.ndarray = field(default_factory=lambda: np.zeros(0))
    slices: dict[str, slice] = field(default_factory=dict)
    efd0: float = 0.0
    pm0: float = 0.0

    @property
    def name(self) -> str:
        return f"{self.machine.MODEL} at bus {self.bus} id {self.id!r}"


_DERIVATIVES = {"GENROU": m.genrou_derivatives, "GENROE": m.genrou_derivatives, "GENSAL": m.gensal_derivatives,
                "GENCLS": m.gencls_derivatives}


_EXCITERS = {"ESAC1A": m.esac1a_derivatives, "EXST1": m.exst1_derivatives, "ESST1A": m.esst1a_derivatives}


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
        gens = [g for g in raw_rec.generators if g.status]
        by_unit: dict[tuple[int, str], list[DyrRecord]] = {}
        for rec in records:
            by_unit.setdefault((rec.bus, rec.id), []).append(rec)
        self.units: list[Unit] = []
        for g in gens:
            machine, controls, unmodelled = m.unit_models(by_unit.pop((g.bus, g.id), []), g.bus, g.id)
            for rec in unmodelled:
                self._unmodelled(rec, strict)
            if isinstance(machine, m.GENCLS):
                machine = m.GENCLS(machine.values, machine.where, xsource=g.zx)
            unit = Unit(g.bus, g.id, self.case.bus_index[g.bus], g.mbase, g.zr, machine, **controls)
            self.units.append(unit)
        for recs in by_unit.values():
            for rec in recs:
                self._unmodelled(rec, strict, "names no generator in service of the RAW")
        self.out: tuple[int, ...] = ()
        self._initialise()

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
        for u in self.units:
            Y[u.row, u.row] += self._y_source(u)
        return Y

    def _y_source(self, u: Unit) -> complex:
        return (u.mbase / self.sbase) / (u.r + 1j * u.machine.xpp)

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
        inj = np.zeros(self.case.n_bus, dtype=complex)
        for u in self.units:
            inj[u.row] += self._y_source(u) * self._source_ri(u, x)
        return self._lu @ inj

    def _source_ri(self, u: Unit, x: np.ndarray) -> complex:
        xs = x[u.slices["machine"]]
        ed, eq = m.source_of(u.machine, xs, u.p)
        return complex(ed, eq) * np.exp(1j * (xs[0] - math.pi / 2))

    # -- initialisation -----------------------------------------------------------------------------
    def _initialise(self) -> None:
        c = self.case
        V = base_power_flow(c, str(self.raw_path))
        self.v0 = V
        Y = build_ybus(c)
        s_bus = V * np.conj(Y @ V) + (c.p_load + 1j * c.q_load)  # generation per bus
        self.y_load = np.conj(c.p_load + 1j * c.q_load) / np.abs(V) ** 2
        pg_bus: dict[int, float] = {}
        for u, pg in zip(self.units, c.pg):
            pg_bus[u.row] = pg_bus.get(u.row, 0.0) + pg
        states: list[np.ndarray] = []
        n = 0
        for u, pg in zip(self.units, c.pg):
            share = pg / pg_bus[u.row] if pg_bus[u.row] else 1.0 / sum(v.row == u.row for v in self.units)
            s = s_bus[u.row] * share * self.sbase / u.mbase  # machine base
            vt = V[u.row]
            i = np.conj(s / vt)
            xm, u.p, efd, pm = m.init_machine(u.machine, u.r, vt, i, self.wb)
            u.efd0, u.pm0 = efd, pm
            controls = m.init_controls(u.machine, xm, u.p, i, abs(vt), efd, pm, u.exciter, u.governor, u.stabiliser)
            blocks = [("machine", xm)]
            for kind, (xb, pb) in controls.items():
                setattr(u, f"p_{kind}", pb)
                blocks.append((kind, xb))
            for name, xb in blocks:
                u.slices[name] = slice(n, n + len(xb))
                n += len(xb)
                states.append(xb)
        self.x0 = np.concatenate(states)
        self.set_out(())

    # -- dynamics ----------------------------------------------------------------------------------
    def rhs(self, t: float, x: np.ndarray, out: dict | None = None) -> np.ndarray:
        V = self.bus_voltages(x)
        dx = np.zeros_like(x)
        for u in self.units:
            sm = u.slices["machine"]
            xs = x[sm]
            e = self._source_ri(u, x)
            i_ri = (e - V[u.row]) / (u.r + 1j * u.machine.xpp)  # machine base
            rot = np.exp(-1j * (xs[0] - math.pi / 2))
            i_dq = i_ri * rot
            vt = abs(V[u.row])
            vs = 0.0
            if u.stabiliser is not None:
                ss = u.slices["stabiliser"]
                d = np.zeros(ss.stop - ss.start)
                vs = m.ieeest_derivatives(x[ss], u.p_stabiliser, xs[1] - 1.0, vt, d)
                dx[ss] = d
            efd = u.efd0
            if u.exciter is not None:
                se = u.slices["exciter"]
                d = np.zeros(se.stop - se.start)
                kind = u.exciter.MODEL
                if kind == "SEXS":
                    efd = m.sexs_derivatives(x[se], u.p_exciter, vt, vs, d)
                elif kind == "DC4B":
                    efd = m.dc4b_derivatives(x[se], u.p_exciter, vt, vs, d)
                elif kind == "IEEET1":
                    efd = m.ieeet1_derivatives(x[se], u.p_exciter, vt, vs, d)
                else:
                    ifd = m.field_of(u.machine, xs, u.p, i_dq.real)
                    fn = _EXCITERS[kind]
                    efd = fn(x[se], u.p_exciter, vt, vs, ifd, d)
                dx[se] = d
            pm = u.pm0
            if u.governor is not None:
                sg = u.slices["governor"]
                d = np.zeros(sg.stop - sg.start)
                fn = {"TGOV1": m.tgov1_derivatives, "HYGOV": m.hygov_derivatives, "IEEEG1": m.ieeeg1_derivatives,
                      "IEESGO": m.ieesgo_derivatives, "GAST": m.gast_derivatives}[u.governor.MODEL]
                pm = fn(x[sg], u.p_governor, xs[1], d)
                dx[sg] = d
            d = np.zeros(sm.stop - sm.start)
            _DERIVATIVES[u.machine.MODEL](xs, u.p, i_dq.real, i_dq.imag, efd, pm, self.wb, self.swing, d)
            dx[sm] = d
            if out is not None:
                out.setdefault("efd", []).append(efd)
                out.setdefault("pm", []).append(pm)
        return dx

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
            f0 = self.rhs(t, x)
            x1 = x + dt * f0
            x = x + 0.5 * dt * (f0 + self.rhs(t + dt, x1))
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
                block, x = self._modified_euler(x, a, b, dt, pts)
                xs.append((outs[k], block))
                continue
            sol = solve_ivp(self.rhs, (a, b), x, method=method, rtol=rtol, atol=atol, t_eval=pts, dense_output=True)
            if not sol.success:
                raise RuntimeError(f"integration failed at t = {sol.t[-1]:.4f} s: {sol.message}")
            xs.append((outs[k], sol.y.T))
            x = sol.sol(b)
        rows = []
        for out, block in xs:
            self.set_out(out)
            for xk in block:
                V = self.bus_voltages(xk)
                extra: dict = {}
                self.rhs(0.0, xk, extra)
                rows.append((xk, V, extra["efd"], extra["pm"]))
        self.set_out(())
        X = np.array([r[0] for r in rows])
        return {"t": t_grid, "x": X, "v": np.array([r[1] for r in rows]),
                "delta": np.array([[xk[u.slices["machine"]][0] for u in self.units] for xk in X]),
                "omega": np.array([[xk[u.slices["machine"]][1] for u in self.units] for xk in X]),
                "efd": np.array([r[2] for r in rows]), "pm": np.array([r[3] for r in rows])}
