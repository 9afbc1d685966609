"""Which part of the detailed machines moves the paper's answer? A decomposition on ieee68_tf.

The paper's cost J against the common droop gain mp (Fig. 3's sweep: +10 % load pulse, the
SG centre-of-inertia frequency, references at mp = 0.0235) and the critical gain, in each
topology, for the machines of the Task-Force DYR taken apart:

- ``classical``: E' behind X'd (the default);
- ``genrou``: the DYR's GENROU records only (constant field voltage, no stabiliser);
- ``genrou+avr``: with their exciters (DC4B x11, SEXS), no stabiliser;
- ``detailed``: the DYR as it is (GENROU, the exciters, IEEEST x12).

Each variant is the shipped grid with records left out of its DYR, so the network, the
GFMs, the engine and the event are the same. Usage::

    python scripts/detailed_study.py [--step 0.0005] [--topologies S1 S4]

Prints a table and writes ``results/detailed_study.json`` (and ``.csv``, one row per gain).
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: The records each variant keeps (None: every record).
VARIANTS = {"classical": None, "genrou": ("GENROU",), "genrou+avr": ("GENROU", "DC4B", "SEXS"), "detailed": None}


def variant_grid(name: str):
    """The shipped ieee68_tf with only the records of ``name`` in its DYR (all for None)."""
    from gfm_env.grid import get_grid

    grid, keep = get_grid("ieee68_tf"), VARIANTS[name]
    if keep is None:
        return grid
    return grid.replace(name=f"ieee68_tf_{name}", dyr=tuple(r for r in grid.dyr if r.model in keep))


def main() -> None:
    from gfm_env.experiments.sweep import sweep_gains, sweep_rows
    from gfm_env.paper import FIG5_DAMPED_MP, MP_RANGE
    from gfm_env.parameters import ModelConfig
    from gfm_env.results import write_csv

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--step", type=float, default=0.0005)
    parser.add_argument("--topologies", nargs="+", default=["S1", "S2", "S3", "S4"])
    args = parser.parse_args()
    logging.disable(logging.WARNING)
    gains = sweep_gains(args.step)
    rows, summary = [], []
    for name in VARIANTS:
        grid = variant_grid(name)
        if set(args.topologies) != set(grid.topologies):
            grid = grid.replace(topologies={t: grid.topologies[t] for t in args.topologies}, cases={})
        config = ModelConfig() if name == "classical" else ModelConfig(machines="detailed")
        t0 = time.perf_counter()
        out = sweep_rows(gains, config, grid=grid)
        seconds = time.perf_counter() - t0
        for r in out:
            rows.append({"variant": name, **r})
        for t in args.topologies:
            on = sorted((r for r in out if r["scenario"] == t and r["mp"] <= MP_RANGE[1]), key=lambda r: r["mp"])
            J = np.array([r["J"] for r in on])
            mp = np.array([r["mp"] for r in on])
            k = int(np.argmin(J))
            summary.append({"variant": name, "topology": t, "optimum": float(mp[k]), "J_min": float(J[k]),
                            "J_low": float(J[0]), "J_mid": float(J[np.argmin(abs(mp - FIG5_DAMPED_MP))]),
                            "J_high": float(J[-1]), "mp_critical": float(on[0]["mp_critical"]),
                            "stable": bool(all(r["stable"] for r in on)), "seconds": seconds})
    print(f"{'variant':12s} {'topology':8s} {'optimum':>8s} {'J_min':>7s} {'J(0.003)':>9s} {'J(0.0125)':>9s} "
          f"{'J(0.022)':>9s} {'critical':>9s}")
    for s in summary:
        print(f"{s['variant']:12s} {s['topology']:8s} {s['optimum']:8.4f} {s['J_min']:7.2f} {s['J_low']:9.2f} "
              f"{s['J_mid']:9.2f} {s['J_high']:9.2f} {s['mp_critical']:9.4f}")
    results = ROOT / "results"
    results.mkdir(exist_ok=True)
    (results / "detailed_study.json").write_text(json.dumps({"step": args.step, "summary": summary}, indent=1))
    write_csv(results / "detailed_study.csv", rows)
    print(f"wrote {results / 'detailed_study.json'}")


if __name__ == "__main__":
    main()
