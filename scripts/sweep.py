"""Sweep the droop gain over S1-S4 (paper Fig. 3): J and its raw terms per gain.

Writes ``results/sweep.csv`` (one row per scenario and gain) and ``results/sweep.png``.
Usage::

    python scripts/sweep.py [--step 0.0005] [--quick] [--config default|bare]
    python scripts/sweep.py --plot-only          # redraw the figure from the CSV
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=0.0005, help="gain step over 0.003-0.022 [pu]")
    parser.add_argument("--quick", action="store_true", help="coarse sweep (step 0.002) for a smoke run")
    parser.add_argument("--config", default="default", help="model preset: default or bare")
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument("--plot-only", action="store_true", help="redraw sweep.png from sweep.csv")
    args = parser.parse_args()
    csv_path, png_path = args.out / "sweep.csv", args.out / "sweep.png"

    from gfm_env.figures import plot_sweep

    if not args.plot_only:
        from gfm_env.devices import preset
        from gfm_env.evaluate import sweep_rows
        from gfm_env.results import write_csv

        step = 0.002 if args.quick else args.step
        if not 0 < step <= 0.019:
            raise SystemExit(f"--step must be in (0, 0.019] pu, got {step}")
        gains = np.append(np.round(np.arange(0.003, 0.022 + 1e-9, step), 6), 0.0235)
        t0 = time.perf_counter()
        rows = sweep_rows(gains, preset(args.config))
        write_csv(csv_path, rows)
        print(f"{len(rows)} events in {time.perf_counter() - t0:.1f} s -> {csv_path}")
        for topology in dict.fromkeys(r["scenario"] for r in rows):
            best = min((r for r in rows if r["scenario"] == topology and r["mp"] <= 0.022), key=lambda r: r["J"])
            print(f"  {topology}: min J {best['J']:.2f} at mp {best['mp']:.4f}")
    plot_sweep(csv_path, png_path)
    print(f"figure -> {png_path}")


if __name__ == "__main__":
    main()
