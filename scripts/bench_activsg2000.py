"""How far the engine reaches: the ACTIVSg2000 synthetic Texas grid (2,000 buses) with classical machines.

A measurement, not a test (docs/speed.md): does the grid build, what does one event cost,
how much memory, and what dominates. The machines are the DYR's GENROU and GENSAL records
read as their classical part (H, D, X'd), and the generators the DYR gives no machine record
(98 units, the grid's wind and solar ones) get a typical GENROU record, read like the others
as H = 3 s, D = 0, X'd = 0.3 pu on their MBASE (a stated stand-in: PSS/E would not initialise
them without a model, and their ZSORCE, 1.0 pu, makes a classical machine that slips on a 1 %
load pulse); GFMs sit at the ``--gfms`` largest loads (a stated
subset: the rule "every load bus" would put 1,350 there); one topology, all in service (the
N-1 rule's power flows are left out). Usage::

    python scripts/bench_activsg2000.py --raw ACTIVSg2000.RAW --dyr ACTIVSg2000_dynamics.dyr [--gfms 100]

Prints a table and writes ``results/bench_activsg2000.json``.
"""

from __future__ import annotations

import argparse
import json
import logging
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

#: The stand-in machine record: T'do T''do T'qo T''qo H D Xd Xq X'd X'q X''d Xl S(1.0) S(1.2).
STAND_IN = "7.0 0.03 0.75 0.05 3.0 0.0 1.8 1.75 0.3 0.55 0.25 0.2 0.1 0.3"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--raw", type=Path, required=True)
    parser.add_argument("--dyr", type=Path, required=True)
    parser.add_argument("--gfms", type=int, default=100, help="GFMs at this many of the largest loads")
    parser.add_argument("--out", type=Path, default=Path("results/bench_activsg2000.json"))
    args = parser.parse_args()
    logging.basicConfig(level=logging.ERROR)
    from threadpoolctl import threadpool_limits

    from gfm_env.grid import from_psse
    from gfm_env.psse import read_dyr, read_raw
    from gfm_env.scenarios import default_disturbance
    from gfm_env.simulator import System, simulate

    times = {}
    with threadpool_limits(limits=1, user_api="blas"):
        t0 = time.perf_counter()
        raw = read_raw(args.raw)
        records = read_dyr(args.dyr)
        times["read_s"] = time.perf_counter() - t0
        machines = {(r.bus, r.id) for r in records if r.model in ("GENCLS", "GENROU", "GENSAL")}
        bare = [g for g in raw.generators if g.status and (g.bus, g.id) not in machines]
        dyr = Path(tempfile.mkdtemp()) / "activsg2000_with_gencls.dyr"
        dyr.write_text(Path(args.dyr).read_text() + "".join(f"{g.bus} 'GENROU' '{g.id}' {STAND_IN} /\n" for g in bare))
        loads = sorted({d.bus: 0.0 for d in raw.loads if d.status and d.pl > 0}, key=lambda b: -sum(
            d.pl for d in raw.loads if d.bus == b and d.status))[:args.gfms]
        t0 = time.perf_counter()
        grid = from_psse(args.raw, dyr, name="activsg2000", gfm_sites=sorted(loads), topologies={"S1": ()})
        times["grid_s"] = time.perf_counter() - t0  # the case, its connectivity and its power flow (no GFM)
        t0 = time.perf_counter()
        system = System("S1", None, grid)
        times["system_s"] = time.perf_counter() - t0  # power flows with the GFMs, initialisation
        t0 = time.perf_counter()
        system.network_at(default_disturbance(), 0.1)
        times["kron_reduction_s"] = time.perf_counter() - t0  # one reduced network (the pulse's)
        t0 = time.perf_counter()
        traj = simulate(system, default_disturbance(), 0.011)
        times["first_event_s"] = time.perf_counter() - t0  # compiles for these sizes, two more reductions
        t0 = time.perf_counter()
        traj = simulate(system, default_disturbance(), 0.011)
        times["event_s"] = time.perf_counter() - t0
    result = {"buses": grid.case.n_bus, "machines_without_record": len(bare), "branches": len(grid.case.f_bus),
              "machines": grid.case.n_gen,
              "gfms": grid.n_gfm, "states": system.n_states, "sources": system.n_sg + system.n_gfm,
              "stable": bool(traj.stable[0]), "derivative_calls": int(traj.stats.n_fev),
              "us_per_derivative_call": times["event_s"] / traj.stats.n_fev * 1e6,
              "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, **times}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    for k, v in result.items():
        print(f"{k:24} {v:.3f}" if isinstance(v, float) else f"{k:24} {v}")
    print(f"wrote {args.out}; max |COI| {np.max(np.abs(traj.dw_coi)):.2e} pu")


if __name__ == "__main__":
    main()
