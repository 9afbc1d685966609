"""ANDES 2.0.0 as a test-time oracle (GPL-3: the dev extra only, never imported by gfm_env).

Two checks of our own code against ANDES's, on the same data:

- :func:`parsed`: what ANDES's PSS/E parser makes of a RAW + DYR, per device, in the per-unit
  values ANDES simulates with, for a field-by-field comparison with our reader;
- :func:`coi_response`: ANDES's centre-of-inertia speed over an event (a load step as a
  shunt switched on, or a line trip) with classical machines, from its fixed-step implicit
  trapezoid at ``h`` and ``h/2`` combined by Richardson extrapolation (the step-converged
  result), and its power flow.

ANDES regularises every branch as ``1 / ((r + 1e-8) + j (x + 1e-8))`` (its ``Line.yhk``); a
comparison at 1e-8 adds the same offsets to our case first (:func:`with_andes_offsets`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

#: ANDES's branch regularisation (``Line.yhk``): r and x each get this much [pu].
ANDES_OFFSET = 1e-8


def load(raw: Path, dyr: Path | None = None, setup: bool = True, **options: object):
    import andes

    andes.config_logger(stream_level=40)
    config = [f"{k}={v}" for k, v in options.items()]
    kwargs = {"addfile": str(dyr)} if dyr is not None else {}
    return andes.load(str(raw), setup=setup, no_output=True, default_config=True, config_option=config, **kwargs)


def parsed(raw: Path, dyr: Path | None = None) -> dict[str, dict[str, np.ndarray]]:
    """ANDES's devices after its parser and setup: per model, the fields we compare (system base)."""
    ss = load(raw, dyr)
    out = {"Bus": {k: np.asarray(getattr(ss.Bus, k).v) for k in ("idx", "Vn", "v0", "a0", "area")}}
    for model in ("PQ", "Shunt", "PV", "Slack", "Line", "GENCLS", "GENROU"):
        dev = getattr(ss, model)
        if dev.n == 0:
            continue
        static = ("bus", "p0", "v0", "Sn", "ra", "xs")
        fields = {"PQ": ("bus", "p0", "q0", "u"), "Shunt": ("bus", "g", "b"), "PV": static, "Slack": static,
                  "Line": ("bus1", "bus2", "r", "x", "b", "tap", "trans"), "GENCLS": ("bus", "M", "D", "xd1"),
                  "GENROU": ("bus", "M", "D", "xd1")}[model]
        out[model] = {k: np.asarray(getattr(dev, k).v) for k in fields}
    return out


def with_andes_offsets(grid):
    """``grid`` with ANDES's branch regularisation in its case (r + 1e-8, x + 1e-8)."""
    case = dataclasses.replace(grid.case, r=grid.case.r + ANDES_OFFSET, x=grid.case.x + ANDES_OFFSET)
    return grid.replace(case=case, name=f"{grid.name}+andes")


def coi_response(raw: Path, dyr: Path, event: dict, t_end: float = 10.0, h: float = 1 / 240
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """ANDES's COI speed deviation [pu] on its time grid at ``h`` and ``h/2``, Richardson-combined
    onto the ``h`` grid; and its power-flow |V| and angles (bus order of the RAW).

    ``event``: ``{"load": (bus, g, b, t)}`` (a shunt of g + jb switched on at t) or
    ``{"trip": (bus1, bus2, t)}`` (the first line between them opened at t).
    """
    runs = []
    for step in (h, h / 2):
        ss = load(raw, dyr, setup=False, **{"TDS.tstep": step, "TDS.fixt": 1, "TDS.shrinkt": 0, "TDS.tf": t_end,
                                           "TDS.no_tqdm": 1, "TDS.criteria": 0, "TDS.tol": 1e-12, "PFlow.tol": 1e-13})
        if "load" in event:
            bus, g, b, t = event["load"]
            ss.add("Shunt", {"idx": "step", "bus": bus, "g": g, "b": b, "u": 0, "Vn": ss.Bus.get("Vn", bus)})
            ss.add("Toggle", {"model": "Shunt", "dev": "step", "t": t})
        else:
            f, k, t = event["trip"]
            line = next(i for i, a, c in zip(ss.Line.idx.v, ss.Line.bus1.v, ss.Line.bus2.v) if {a, c} == {f, k})
            ss.add("Toggle", {"model": "Line", "dev": line, "t": t})
        ss.setup()
        ss.PFlow.run()
        V, a = ss.Bus.v.v.copy(), ss.Bus.a.v.copy()
        ss.TDS.run()
        t = np.array(ss.dae.ts.t)
        omega = np.array(ss.dae.ts.x[:, ss.GENCLS.omega.a])
        M = ss.GENCLS.M.v  # on the system base after setup
        runs.append((t, omega @ M / M.sum() - 1.0))
    (t1, c1), (t2, c2) = runs
    rich = (4 * np.interp(t1, t2, c2) - c1) / 3  # trapezoid: second order
    return t1, rich, V, a
