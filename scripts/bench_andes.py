"""ANDES's time for our event, measured in the same run as ours (docs/speed.md; a measurement, not a test).

Per grid: the 10-s load step of the ANDES cross-check (10 % at the first GFM bus, at 1 s),
simulated by ANDES 2.0.0 (classical machines, the GFMs left out: ANDES has no REGFM_A1,
constant-impedance loads) at its default step settings, and by our engine twice, on the same
inert-GFM system ANDES sees and on the grid with its 35 (or however many) GFMs active.
ANDES is GPL-3 and lives in the dev extra (``pip install -e ".[dev]"``); this script is not
imported by gfm_env. Usage::

    python scripts/bench_andes.py [--grid kundur ieee39 ieee68_tf] [--repeats 3]

Prints a table and writes ``results/bench_andes.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from gfm_env.grid import get_grid
from gfm_env.parameters import GFMSizing, ModelConfig
from gfm_env.scenarios import Disturbance, LoadChange
from gfm_env.simulator import System, simulate

INERT = ModelConfig(sizing=GFMSizing(rating_factor=1e-9), inertia_scale=1.0, damping_scale=1.0)


def andes_seconds(raw: Path, dyr: Path, bus: int, g: float, b: float, repeats: int) -> tuple[float, float]:
    """Best-of-``repeats`` wall time of ANDES's load, power flow and 10-s TDS, and of the TDS alone."""
    import andes

    andes.config_logger(stream_level=40)
    total, tds = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ss = andes.load(str(raw), addfile=str(dyr), setup=False, no_output=True, default_config=True,
                        config_option=["TDS.tf=10", "TDS.no_tqdm=1", "TDS.criteria=0"])
        ss.add("Shunt", {"idx": "step", "bus": bus, "g": g, "b": b, "u": 0, "Vn": ss.Bus.get("Vn", bus)})
        ss.add("Toggle", {"model": "Shunt", "dev": "step", "t": 1.0})
        ss.setup()
        ss.PFlow.run()
        t1 = time.perf_counter()
        ss.TDS.run()
        t2 = time.perf_counter()
        total.append(t2 - t0)
        tds.append(t2 - t1)
    return min(total), min(tds)


def ours_seconds(system: System, event: Disturbance, repeats: int) -> float:
    simulate(system, event, 0.011, t_end=10.0)  # compile and cache the event's network
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(system, event, 0.011, t_end=10.0)
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", nargs="+", default=["kundur", "ieee39", "ieee68_tf"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("results/bench_andes.json"))
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.grid:
            grid = get_grid(name)
            raw, dyr = grid.to_psse(Path(tmp) / f"{name}.raw", Path(tmp) / f"{name}.dyr", gfms=False, classical=True)
            bus = grid.gfm_buses[0]
            inert, active = System("S1", INERT, grid), System("S1", None, grid)
            row = grid.case.bus_index[bus]
            V0 = abs(inert.pf.V[row])
            g, b = 0.1 * grid.case.p_load[row] / V0 ** 2, -0.1 * grid.case.q_load[row] / V0 ** 2
            event = Disturbance(loads=(LoadChange(0.1, buses=(bus,), t_on=1.0),))
            a_total, a_tds = andes_seconds(raw, dyr, bus, g, b, args.repeats)
            rows.append({"grid": name, "buses": grid.case.n_bus, "machines": grid.case.n_gen, "gfms": grid.n_gfm,
                         "andes_total_s": a_total, "andes_tds_s": a_tds,
                         "ours_inert_s": ours_seconds(inert, event, args.repeats),
                         "ours_gfm_s": ours_seconds(active, event, args.repeats)})
    import andes

    result = {"rows": rows, "conditions": {"andes": andes.__version__, "andes_settings": "defaults (TDS.tf=10)",
                                           "ours": "simulate, default tolerances", "repeats": args.repeats,
                                           "host": platform.node(), "python": platform.python_version()}}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"{'grid':10} {'buses':>5} {'SGs':>4} {'GFMs':>4} {'ANDES all':>10} {'ANDES TDS':>10} {'ours inert':>11} "
          f"{'ours GFMs':>10}")
    for r in rows:
        print(f"{r['grid']:10} {r['buses']:5d} {r['machines']:4d} {r['gfms']:4d} {r['andes_total_s'] * 1e3:8.0f} ms "
              f"{r['andes_tds_s'] * 1e3:8.0f} ms {r['ours_inert_s'] * 1e3:9.1f} ms {r['ours_gfm_s'] * 1e3:8.1f} ms")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
