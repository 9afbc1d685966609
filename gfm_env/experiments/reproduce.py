"""Reproduce the paper end to end: Fig. 3, Fig. 4, Fig. 5, the agent benchmark, a report.

A :class:`~gfm_env.experiments.study.Study` of three stamped steps (the sweep, the ESC
tracking, the Fig. 5 response), then the benchmark (a study of its own in
``<out>/benchmark``), then the figures and ``report.md``, drawn from the result files only.
On another grid (``--grid``) the same study runs on its topologies and Switching cases, the
report states ours beside the paper's only for the 68-bus grids, and the benchmark (the
paper's grid's) is left out.
A step is skipped only when its files are intact and carry the stamp it would write, so an
interrupted run resumes where it stopped and a full run after ``--quick`` redoes
everything (``force=True`` redoes it anyway).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gfm_env.executor import Executor
from gfm_env.experiments.benchmark import FULL as BENCH_FULL
from gfm_env.experiments.benchmark import QUICK as BENCH_QUICK
from gfm_env.experiments.benchmark import SCENARIOS, Benchmark, BenchmarkBudget
from gfm_env.experiments.fig5 import FIG5_DAMPED_PP_HZ, FIG5_OSCILLATING_PP_HZ
from gfm_env.experiments.study import Step, Study
from gfm_env.experiments.sweep import QUICK_STEP, STEP, grid_field, machines_field
from gfm_env.grid import DEFAULT_GRID, GRIDS, Grid, as_grid, is_default
from gfm_env.paper import COST_LEVELS, ESC_BANDS, FIG5_DAMPED_MP, FIG5_LATE, FIG5_T_END, MP_RANGE, OPTIMA, REFERENCE_MP
from gfm_env.parameters import MACHINE_KINDS
from gfm_env.results import read_frame, write_csv

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Budget:
    """Sizes of a run.

    Attributes:
        sweep_step: Gain step of the Fig. 3 sweep [pu].
        benchmark: The agent benchmark's budget (:mod:`gfm_env.experiments.benchmark`).
    """

    sweep_step: float
    benchmark: BenchmarkBudget


QUICK = Budget(sweep_step=QUICK_STEP, benchmark=dataclasses.replace(BENCH_QUICK, scenarios=("case2", "random")))
FULL = Budget(sweep_step=STEP, benchmark=BENCH_FULL)


# -- simulation steps (each writes CSV) --------------------------------------------------
def run_sweep(out: Path, step: float, executor: Executor | None = None, grid: str | Grid = DEFAULT_GRID,
              machines: str = "classical") -> None:
    """Fig. 3 data: J and its terms vs mp in the grid's topologies, S1-S4 (``sweep.csv``)."""
    from gfm_env.experiments.sweep import run_sweep as sweep

    sweep(out, step, executor=executor, grid=grid, machines=machines)


def run_esc_tracking(out: Path, grid: str | Grid = DEFAULT_GRID, machines: str = "classical") -> None:
    """Fig. 4 data: relay ESC gain and cost per iteration in the grid's Switching cases, the
    paper's 1-3 (``esc_tracking.csv``)."""
    from agents import Oracle, RelayESC
    from gfm_env.config import make_config
    from gfm_env.env import layout_of
    from gfm_env.experiments.rollouts import env_kwargs, run_policies
    from gfm_env.paper import N_EVENTS

    best = _optima(out)
    rows = []
    on = ({} if is_default(grid) else {"grid": grid}) | ({} if machines == "classical" else {"machines": machines})
    for case in sorted(as_grid(grid).cases):
        env_id, extra = SCENARIOS["case1"][0], {"case": case}
        layout = layout_of(make_config(**env_kwargs(env_id, **extra, **on, observe_topology=True)))
        esc = run_policies({"esc": RelayESC()}, env_id, [0], N_EVENTS, **extra, **on)["esc"]
        oracle = run_policies({"o": Oracle(best, layout=layout)}, env_id, [0], N_EVENTS, **extra, **on,
                              observe_topology=True)["o"]
        for t in range(esc.J.shape[1]):
            rows.append({"case": case, "iteration": t, "mp": esc.mp[0, t], "J": esc.J[0, t],
                         "topology": esc.topology[0, t], "mp_oracle": oracle.mp[0, t], "J_oracle": oracle.J[0, t]})
    write_csv(out / "esc_tracking.csv", rows)


def fig5_gains(out: Path) -> tuple[float, ...]:
    """The gains of Fig. 5: the one relay ESC settles on in S1 (mean of its last 10 events
    in case 1), the paper's damped 0.0125, and 0.0235."""
    tracking = read_frame(out / "esc_tracking.csv")
    s1 = tracking[(tracking["case"] == 1) & (tracking["topology"] == "S1")]
    mp_esc = float(np.round(np.mean(s1["mp"].to_numpy(float)[-10:]), 4))
    return tuple(dict.fromkeys((mp_esc, FIG5_DAMPED_MP, REFERENCE_MP)))


def run_fig5(out: Path, grid: str | Grid = DEFAULT_GRID, machines: str = "classical") -> None:
    """Fig. 5 data: frequencies after tripping 26-28 (the grid's first line out in S2) with
    +20 % load (sustained) over 20 s, at :func:`fig5_gains` (``fig5.csv``)."""
    from gfm_env.devices import ModelConfig
    from gfm_env.experiments.fig5 import fig5_response
    from gfm_env.simulator import get_system

    gains = fig5_gains(out)
    config = None if machines == "classical" else ModelConfig(machines=machines)
    traj, _ = fig5_response(get_system("S1", config, grid=grid), gains)
    rows = []
    for k, t in enumerate(traj.t):
        for b, mp in enumerate(gains):
            f = 60 * traj.dw_gfm[b, k]
            rows.append({"mp": mp, "t": float(t), "coi_hz": float(60 * traj.dw_coi[b, k]), "gfm_min_hz": float(f.min()),
                         "gfm_max_hz": float(f.max()), "gfm_mean_hz": float(f.mean()), "stable": bool(traj.stable[b])})
    write_csv(out / "fig5.csv", rows)


def _optima(out: Path) -> dict[str, float]:
    from agents.fixed import optima_from_sweep

    return optima_from_sweep(out / "sweep.csv")


# -- figures and report (read results only) ----------------------------------------------
def draw(out: Path, grid: str | Grid = DEFAULT_GRID, machines: str = "classical") -> None:
    """All figures and ``report.md`` from the result files."""
    from gfm_env.figures import plot_esc_tracking, plot_fig5, plot_sweep

    name = as_grid(grid).name
    title = "" if is_default(grid) else f"grid {name}"
    if machines != "classical":
        title += f", {machines} machines"
    plot_sweep(out / "sweep.csv", out / "fig3_cost_vs_droop.png", paper=name.startswith("ieee68"), title=title)
    plot_esc_tracking(out / "esc_tracking.csv", out / "fig4_esc_tracking.png")
    plot_fig5(out / "fig5.csv", out / "fig5_frequency_response.png")
    if is_default(grid):
        write_report(out)
    else:
        write_grid_report(out, as_grid(grid), machines)


def write_report(out: Path) -> None:
    """``report.md``: the figures and each paper number beside ours."""
    best = _optima(out)
    sweep = read_frame(out / "sweep.csv")
    lines = ["# gfm_env reproduction report", "",
             "Model: `ModelConfig()` defaults, the v2 and v3 env ids (docs/calibration.md); event: +10 % load pulse "
             "0-5 s, "
             "10-s window; "
             f"cost on the SG centre-of-inertia frequency, references at mp = {REFERENCE_MP}.", "",
             "![Fig. 3](fig3_cost_vs_droop.png)", "", "| quantity | paper | ours | note |", "|---|---|---|---|"]
    for t in OPTIMA:
        on = sweep[sweep["scenario"] == t]
        in_range = on[on["mp"] <= MP_RANGE[1]]
        curve = dict(zip(in_range["mp"], in_range["J"]))
        J = list(curve.values())
        at_paper = curve[min(curve, key=lambda m: abs(m - OPTIMA[t]))]
        gap = abs(best[t] - OPTIMA[t])
        note = "matches within 0.001" if gap <= 0.001 + 1e-9 else (
            f"differs by {gap:.4f}; at the paper's gain J is {100 * (at_paper / min(J) - 1):.1f} % above our "
            "minimum (the bottom is flat; docs/calibration.md)")
        lines.append(f"| optimum {t} | ≈ {OPTIMA[t]} | {best[t]:.4f} | {note} |")
        lines.append(f"| J over {MP_RANGE[0]}-{MP_RANGE[1]}, {t} | {COST_LEVELS[t]} | {min(J):.1f}-{max(J):.1f} | "
                     f"ours is normalised at mp = {REFERENCE_MP} (J = 42 there); the paper's baseline is unstated |")
        critical = on["mp_critical"].dropna().unique() if "mp_critical" in on else []
        if len(critical):
            mp_c = float(critical[0])
            lines.append(f"| critical gain {t} (linearised) | not stated (0.0235 oscillates in Fig. 5, 0.0125 does "
                         f"not) | {mp_c:.4f} | {'gains above it are unstable; ' if mp_c < REFERENCE_MP else ''}"
                         "`gfm_env.linear.critical_gain` |")
    order = best["S1"] <= best["S2"] <= best["S3"] and best["S1"] < best["S3"]
    lines.append(f"| optimum order | S1 < S2 < S3 | {'S1 <= S2 <= S3' if order else 'not ordered'} | |")
    tracking = read_frame(out / "esc_tracking.csv")
    for (case, topo), band in ESC_BANDS.items():
        mp = tracking[(tracking["case"] == case) & (tracking["topology"] == topo)]["mp"].to_numpy(float)[-10:]
        lines.append(f"| ESC band, case {case}, {topo} | {band} | {min(mp):.4f}-{max(mp):.4f} | relay step K = "
                     f"{0.1 * (MP_RANGE[1] - MP_RANGE[0]):.4f} pu (10 % of the range) |")
    fig5 = read_frame(out / "fig5.csv")
    for mp in sorted(fig5["mp"].unique()):
        late = fig5[(fig5["mp"] == mp) & (fig5["t"] >= FIG5_LATE - 1e-9)]
        pp = float(late["gfm_max_hz"].max()) - float(late["gfm_min_hz"].min())
        oscillating = mp >= REFERENCE_MP
        met = pp >= FIG5_OSCILLATING_PP_HZ if oscillating else pp <= FIG5_DAMPED_PP_HZ
        want = f">= {FIG5_OSCILLATING_PP_HZ}" if oscillating else f"<= {FIG5_DAMPED_PP_HZ:g}"
        lines.append(f"| Fig. 5, mp = {mp}: GFM frequency peak-to-peak over {FIG5_LATE:g}-{FIG5_T_END:g} s | "
                     f"{'severe, sustained oscillation' if oscillating else 'damped'} | {pp:.3g} Hz | "
                     f"{'met' if met else 'not met'} (asked {want} Hz) |")
    lines += ["", "![Fig. 4](fig4_esc_tracking.png)", "", "![Fig. 5](fig5_frequency_response.png)", "",
              "## Agent benchmark", "", (out / "benchmark" / "benchmark.md").read_text(), "",
              "![benchmark](benchmark/benchmark_droop_cost.png)", "",
              "![learning curves](benchmark/learning_curve.png)", ""]
    lines += ["## Spatial droop (paper's future work)", ""] + _spatial_section(out)
    lines += ["## The cost's weights (the paper's sensitivity figure)", ""] + _weights_section(out)
    tmp = out / "report.tmp"
    tmp.write_text("\n".join(lines))
    tmp.replace(out / "report.md")


def write_grid_report(out: Path, grid: Grid, machines: str = "classical") -> None:
    """``report.md`` of the study on another grid: per topology the optimum, the cost's range,
    its shape (convex on the grid of gains? an interior optimum?) and the critical gain; the
    relay ESC's band after each switch; Fig. 5's oscillation. The paper's numbers are the
    68-bus's, so they stand beside ours only for ``ieee68_tf``."""
    from gfm_env.paper import OPTIMA

    best = _optima(out)
    sweep = read_frame(out / "sweep.csv")
    paper = grid.name.startswith("ieee68")
    lines = [f"# gfm_env reproduction report: grid {grid.name}", "",
             f"{grid!r}; {grid.source}. Model: `ModelConfig()` defaults"
             + ("" if machines == "classical" else f" with `machines={machines!r}` (the DYR's models)")
             + "; event: +10 % load pulse 0-5 s, 10-s "
             f"window; cost on the SG centre-of-inertia frequency, references at mp = {REFERENCE_MP}. Topologies: "
             + "; ".join(f"{t} ({', '.join(o) + ' out' if o else 'all in service'})"
                         for t, o in grid.topologies.items()) + ".", "", "![Fig. 3](fig3_cost_vs_droop.png)", "",
             "| topology | optimum [pu] | " + ("paper (68-bus) | " if paper else "") + "J range | convex on the "
             "gain grid | interior optimum | critical gain [pu] |",
             "|---|---|" + ("---|" if paper else "") + "---|---|---|---|"]
    for t in grid.topology_names:
        on = sweep[(sweep["scenario"] == t) & (sweep["mp"] <= MP_RANGE[1])].sort_values("mp")
        J = on["J"].to_numpy(float)
        slopes = np.diff(J) / np.diff(on["mp"].to_numpy(float))
        convex = bool(np.all(np.diff(slopes) >= -1e-9))
        interior = MP_RANGE[0] < best[t] < MP_RANGE[1]
        critical = on["mp_critical"].dropna().unique()
        lines.append(f"| {t} | {best[t]:.4f} | " + (f"≈ {OPTIMA.get(t, float('nan'))} | " if paper else "")
                     + f"{J.min():.1f}-{J.max():.1f} | {'yes' if convex else 'no'} | {'yes' if interior else 'no'} | "
                     + (f"{float(critical[0]):.4f}" if len(critical) else "-") + " |")
    tracking = read_frame(out / "esc_tracking.csv")
    lines += ["", "Relay ESC (the paper's Algorithm 1, x0 at 90 % of the range, K = 10 %) in each Switching case: "
              "the band of its last 10 gains in each topology, and the topology's optimum.", "",
              "| case | topology | ESC band [pu] | optimum [pu] |", "|---|---|---|---|"]
    for case in sorted(grid.cases):
        on = tracking[tracking["case"] == case]
        for topo in dict.fromkeys(on["topology"]):
            mp = on[on["topology"] == topo]["mp"].to_numpy(float)[-10:]
            lines.append(f"| {case} | {topo} | {min(mp):.4f}-{max(mp):.4f} | {best[topo]:.4f} |")
    fig5 = read_frame(out / "fig5.csv")
    lines += ["", f"Fig. 5 (trip {grid.fig5_branch()} with +20 % load, sustained): GFM frequency peak-to-peak over "
              f"{FIG5_LATE:g}-{FIG5_T_END:g} s.", "", "| mp [pu] | peak-to-peak [Hz] | stable |", "|---|---|---|"]
    for mp in sorted(fig5["mp"].unique()):
        on = fig5[fig5["mp"] == mp]
        late = on[on["t"] >= FIG5_LATE - 1e-9]
        pp = float(late["gfm_max_hz"].max()) - float(late["gfm_min_hz"].min())
        lines.append(f"| {mp} | {pp:.3g} | {bool(on['stable'].all())} |")
    lines += ["", "![Fig. 4](fig4_esc_tracking.png)", "", "![Fig. 5](fig5_frequency_response.png)", "",
              "The agent benchmark runs on the paper's grid only (`gfm-env reproduce` without `--grid`).", ""]
    tmp = out / "report.tmp"
    tmp.write_text("\n".join(lines))
    tmp.replace(out / "report.md")


def _spatial_section(out: Path) -> list[str]:
    """The spatial study's block when ``<out>/spatial`` holds an intact one, else how to make it
    (it is not part of the reproduction: about 40 minutes here, ``gfm-env spatial --full``)."""
    from gfm_env.provenance import status

    folder = out / "spatial"
    if status(folder / "spatial_summary.csv") != "ok" or not (folder / "spatial.md").exists():
        return ["Not run here: `gfm-env spatial --full --out " + str(folder) + "` makes it (the README has the "
                "numbers of the last full run).", ""]
    return [(folder / "spatial.md").read_text(), "", "![areas and zonal optima](spatial/spatial_network.png)", "",
            "![learning curves, MIMO modes](spatial/spatial_learning_curve.png)", ""]


class Reproduction(Study):
    """The paper's figures in ``out``: the sweep, the ESC tracking and the Fig. 5 response
    as stamped steps (:class:`~gfm_env.experiments.study.Study`)."""

    def __init__(self, out: Path, budget: Budget, force: bool = False, executor: Executor | None = None,
                 jobs: int = 1, grid: str | Grid = DEFAULT_GRID, machines: str = "classical"):
        super().__init__(Path(out), force=force, executor=executor, jobs=jobs)
        self.kind = "reproduce"
        self.record_name = "reproduce_run.json"
        self.budget, self.grid, self.machines = budget, grid, machines

    def record_fields(self) -> dict:
        return {"sweep_step": self.budget.sweep_step}

    def steps(self) -> list[Step]:
        out, step, grid, machines = self.out, self.budget.sweep_step, self.grid, self.machines
        on = grid_field(grid) | machines_field(machines)
        return [Step("sweep", ("sweep.csv",), lambda: run_sweep(out, step, self.executor, grid, machines),
                     lambda: {"sweep_step": step, **on}),
                Step("esc tracking", ("esc_tracking.csv",), lambda: run_esc_tracking(out, grid, machines),
                     lambda: on, reads=("sweep.csv",)),
                Step("fig5", ("fig5.csv",), lambda: run_fig5(out, grid, machines), lambda: on,
                     reads=("esc_tracking.csv",))]


def _weights_section(out: Path) -> list[str]:
    """The weights study's block when ``<out>/weights`` holds an intact one, else how to make it
    (about 15 s: ``gfm-env weights``)."""
    from gfm_env.provenance import status

    folder = out / "weights"
    if status(folder / "weights.md") != "ok":
        return ["Not run here: `gfm-env weights --out " + str(folder) + "` makes it (docs/weights.md has the "
                "numbers).", ""]
    return [(folder / "weights.md").read_text(), "", "![weights](weights/weights.png)", ""]


def reproduce(out: Path = Path("results"), quick: bool = False, force: bool = False,
              executor: Executor | None = None, grid: str | Grid = DEFAULT_GRID, machines: str = "classical") -> Path:
    """Run every step whose results are missing or were made with another budget, version or
    code, then the benchmark (the paper's grid only), then draw the figures and the report;
    returns report.md.

    ``executor`` runs the sweep's and the benchmark's tasks (default: the benchmark's
    local processes, :data:`~gfm_env.experiments.benchmark.DEFAULT_JOBS`).
    """
    from gfm_env.experiments.benchmark import DEFAULT_JOBS
    from gfm_env.results import folder_lock

    budget = QUICK if quick else FULL
    with folder_lock(out):
        Reproduction(out, budget, force=force, executor=executor, jobs=DEFAULT_JOBS, grid=grid,
                     machines=machines).run()
        if is_default(grid):
            Benchmark(out / "benchmark", budget.benchmark, force=force, executor=executor).run()
        draw(out, grid, machines)
    return out / "report.md"


def main(argv: list[str] | None = None) -> None:
    import argparse

    from gfm_env import executor as executors
    from gfm_env.experiments.benchmark import DEFAULT_JOBS
    from gfm_env.experiments.flags import check_out, locked

    parser = argparse.ArgumentParser(prog="gfm-env reproduce",
                                     description="Fig. 3-5, the agent benchmark and report.md under --out")
    parser.add_argument("--quick", action="store_true", help="smoke run (about a minute)")
    parser.add_argument("--force", action="store_true", help="redo steps whose results exist")
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument("--grid", default=DEFAULT_GRID, help=f"the grid, among {sorted(GRIDS)}")
    parser.add_argument("--machines", default="classical", help="classical (the default) or detailed (the grid's DYR "
                        "models: a PSS/E grid, docs/detailed.md)")
    executors.add_arguments(parser, jobs=DEFAULT_JOBS)
    args = parser.parse_args(argv)
    check_out(parser, args.out)
    if args.grid not in GRIDS:
        parser.error(f"--grid must be one of {sorted(GRIDS)}, got {args.grid!r}")
    if args.machines not in MACHINE_KINDS:
        parser.error(f"--machines must be one of {', '.join(MACHINE_KINDS)}, got {args.machines!r}")
    if args.machines == "detailed" and not as_grid(args.grid).dyr:
        parser.error(f"--machines detailed needs a grid with DYR models (ieee68_tf, ieee39, kundur), got --grid "
                     f"{args.grid}")
    with locked(parser, args.out), executors.from_args(parser, args) as executor:
        report = reproduce(args.out, quick=args.quick, force=args.force, executor=executor, grid=args.grid,
                           machines=args.machines)
    print(f"report -> {report}")
