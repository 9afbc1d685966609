"""Sweep the droop gain over a grid's topologies (paper Fig. 3: S1-S4): J and its raw terms per gain.

Writes ``<out>/sweep.csv`` (one row per scenario and gain) and ``<out>/sweep.png``.
Command line (``gfm-env sweep`` or ``python scripts/sweep.py``)::

    gfm-env sweep [--step 0.0005] [--quick] [--config default|bare|limited] [--grid ieee68] [--out results]
    gfm-env sweep --executor ray [--ray-address HOST:PORT]   # one task per topology on Ray
    gfm-env sweep --plot-only          # redraw the figure from the CSV

Each topology is one task (a batched simulation over every gain), so ``--executor``
(:mod:`gfm_env.executor`) changes where the work runs, never the numbers.
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

import numpy as np

from gfm_env import executor as executors
from gfm_env.devices import ModelConfig
from gfm_env.evaluate import score
from gfm_env.executor import Executor, mapper
from gfm_env.experiments.flags import check_out, locked
from gfm_env.experiments.study import Step, Study
from gfm_env.grid import DEFAULT_GRID, GRIDS, Grid, as_grid
from gfm_env.metrics import CostSpec
from gfm_env.paper import MP_RANGE, REFERENCE_MP
from gfm_env.scenarios import Disturbance
from gfm_env.simulator import get_system

logger = logging.getLogger(__name__)

#: Gain step of the full sweep and of ``--quick`` [pu].
STEP, QUICK_STEP = 0.0005, 0.002


def sweep_gains(step: float) -> np.ndarray:
    """The paper's gain range at ``step``, plus the baseline gain [pu].

    Raises:
        ValueError: ``step`` is not in (0, range width].
    """
    lo, hi = MP_RANGE
    if not (np.isfinite(step) and 0 < step <= hi - lo):
        raise ValueError(f"step must be in (0, {hi - lo:g}] pu, got {step!r}")
    return np.append(np.round(np.arange(lo, hi + 1e-9, step), 6), REFERENCE_MP)


def sweep_rows(gains: np.ndarray, config: ModelConfig | None = None, spec: CostSpec | None = None,
               disturbance: Disturbance | None = None, t_end: float = 10.0,
               executor: Executor | None = None, grid: str | Grid = DEFAULT_GRID) -> list[dict[str, object]]:
    """J, raw and normalised terms and standard metrics for every gain in every topology of ``grid``.

    One task per topology (a batched simulation over all gains, :func:`topology_rows`),
    run by ``executor`` (default: here, in order); one row per (topology, gain), the
    columns of ``results/sweep.csv``.
    """
    tasks = [(topology, np.asarray(gains, dtype=float), config, spec, disturbance, t_end, grid)
             for topology in as_grid(grid).topology_names]
    return [row for rows in mapper(executor)(topology_rows, tasks) for row in rows]


def topology_rows(task: tuple) -> list[dict[str, object]]:
    """The sweep rows of one topology: ``(topology, gains, config, spec, disturbance, t_end[, grid])``.

    Each row also carries the topology's critical gain (``mp_critical``, where the
    linearised system loses stability, :func:`gfm_env.linear.critical_gain`) and whether
    its gain lies below it (``small_signal_stable``)."""
    from gfm_env.linear import critical_gain

    topology, gains, config, spec, disturbance, t_end, *grid = task
    system = get_system(topology, config, *grid)
    sc = score(system, disturbance, gains, spec=spec, t_end=t_end)
    mp_critical = critical_gain(system)
    rows = []
    for i, mp in enumerate(gains):
        row = {"scenario": topology, "mp": float(mp), "J": float(sc.J[i]), "mp_critical": mp_critical,
               "small_signal_stable": bool(mp < mp_critical)}
        row.update({k: float(v[i]) for k, v in sc.raw.items()})
        row.update({f"{k}_norm": float(v[i]) for k, v in sc.normalised.items()})
        row["stable"] = bool(sc.stable[i])
        rows.append(row)
    return rows


def run_sweep(out: Path, step: float = STEP, config: str = "default", executor: Executor | None = None,
              grid: str | Grid = DEFAULT_GRID, machines: str = "classical") -> Path:
    """J and its terms vs mp in the grid's topologies under preset ``config`` with ``machines``
    (``ModelConfig.machines``); writes and returns ``sweep.csv``."""
    from gfm_env.devices import preset
    from gfm_env.results import write_csv

    model = preset(config) if machines == "classical" else preset(config).replace(machines=machines)
    rows = sweep_rows(sweep_gains(step), model, executor=executor, grid=grid)
    path = Path(out) / "sweep.csv"
    write_csv(path, rows)
    return path


class Sweep(Study):
    """The sweep as a study of one stamped step (``sweep.csv``), so a rerun with the same
    step, preset and code reuses it."""

    def __init__(self, out: Path, step: float = STEP, config: str = "default", executor: Executor | None = None,
                 force: bool = False, grid: str | Grid = DEFAULT_GRID):
        super().__init__(Path(out), force=force, executor=executor)
        self.kind, self.step, self.config, self.grid = "sweep", step, config, grid
        self.record_name = "sweep_run.json"

    def steps(self) -> list[Step]:
        return [Step("sweep", ("sweep.csv",),
                     lambda: run_sweep(self.out, self.step, self.config, self.executor, self.grid),
                     lambda: {"sweep_step": self.step, "config": self.config, **grid_field(self.grid)})]


def machines_field(machines: str) -> dict[str, object]:
    """A stamp's machines field: nothing for the classical default (its stamps stay as they were)."""
    return {} if machines == "classical" else {"machines": machines}


def grid_field(grid: str | Grid) -> dict[str, object]:
    """A stamp's grid field: nothing for the default grid (its stamps stay as they were), else
    the grid's name and data hash."""
    from gfm_env.grid import is_default

    if is_default(grid):
        return {}
    g = as_grid(grid)
    return {"grid": {"name": g.name, "data_hash": g.data_hash}}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="gfm-env sweep", description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=STEP, help=f"gain step over {MP_RANGE} [pu]")
    parser.add_argument("--quick", action="store_true", help=f"coarse sweep (step {QUICK_STEP}) for a smoke run")
    parser.add_argument("--config", default="default", help="model preset: default, bare or limited")
    parser.add_argument("--grid", default=DEFAULT_GRID, help=f"the grid, among {sorted(GRIDS)}")
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument("--plot-only", action="store_true", help="redraw sweep.png from sweep.csv")
    parser.add_argument("--force", action="store_true", help="redo the sweep even if its file is up to date")
    executors.add_arguments(parser)
    args = parser.parse_args(argv)
    check_out(parser, args.out)
    from gfm_env.devices import PRESETS

    if args.config not in PRESETS:
        parser.error(f"--config must be one of {', '.join(PRESETS)}, got {args.config!r}")
    if args.grid not in GRIDS:
        parser.error(f"--grid must be one of {sorted(GRIDS)}, got {args.grid!r}")
    csv_path = args.out / "sweep.csv"

    from gfm_env.figures import plot_sweep
    from gfm_env.provenance import ProvenanceError, verified
    from gfm_env.results import read_frame

    if not args.plot_only:
        step = QUICK_STEP if args.quick else args.step
        try:
            sweep_gains(step)
        except ValueError as err:
            parser.error(f"--step: {err}")
        with locked(parser, args.out), executors.from_args(parser, args) as executor:
            t0 = time.perf_counter()
            Sweep(args.out, step, args.config, executor, force=args.force, grid=args.grid).run()
        rows = read_frame(csv_path)
        print(f"{len(rows)} events in {time.perf_counter() - t0:.1f} s -> {csv_path}")
        for topology, on in rows[rows["mp"] <= MP_RANGE[1]].groupby("scenario", sort=False):
            best = on.loc[on["J"].idxmin()]
            print(f"  {topology}: min J {best['J']:.2f} at mp {best['mp']:.4f}")
    else:
        try:
            columns = set(read_frame(verified(csv_path)).columns)
        except ProvenanceError as err:
            parser.error(f"--plot-only: {err} (gfm-env sweep --out {args.out} makes it)")
        missing = sorted({"scenario", "mp", "J", "stable"} - columns)
        if missing:
            parser.error(f"--plot-only: {csv_path} is not a sweep table: no column {missing}")
    plot_sweep(csv_path, args.out / "sweep.png", paper=args.grid.startswith("ieee68"),
               title="" if args.grid == DEFAULT_GRID else f"grid {args.grid}")
    print(f"figure -> {args.out / 'sweep.png'}")
