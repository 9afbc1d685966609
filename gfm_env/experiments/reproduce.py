"""Reproduce the paper end to end: Fig. 3, Fig. 4, Fig. 5, the agent benchmark, a report.

Each step writes its result files atomically and is skipped when they already exist, so
an interrupted run resumes where it stopped (``force=True`` redoes everything). Figures
and the report are drawn from the result files only.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gfm_env.experiments.sweep import QUICK_STEP, STEP
from gfm_env.paper import COST_LEVELS, ESC_BANDS, MP_RANGE, OPTIMA, REFERENCE_MP
from gfm_env.results import read_csv, write_csv

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Budget:
    """Sizes of a run.

    Attributes:
        sweep_step: Gain step of the Fig. 3 sweep [pu].
        seeds: Seeds per benchmark scenario.
        train_events: SB3 training events per algorithm.
        scenarios: Benchmark scenarios.
        hyperparams: Per-algorithm overrides of the YAML (the quick run's short rollouts).
    """

    sweep_step: float
    seeds: int
    train_events: dict[str, int]
    scenarios: tuple[str, ...]
    hyperparams: dict[str, dict] = field(default_factory=dict)


QUICK = Budget(sweep_step=QUICK_STEP, seeds=2, train_events={"ppo": 64}, scenarios=("case2", "random"),
               hyperparams={"ppo": {"n_envs": 4, "n_steps": 16, "batch_size": 64}})
FULL = Budget(sweep_step=STEP, seeds=10, train_events={"ppo": 4000, "sac": 2000, "td3": 2000},
              scenarios=("case1", "case2", "case3", "random"))


# -- simulation steps (each writes CSV) --------------------------------------------------
def run_sweep(out: Path, step: float) -> None:
    """Fig. 3 data: J and its terms vs mp in S1-S4 (``sweep.csv``)."""
    from gfm_env.experiments.sweep import run_sweep as sweep

    sweep(out, step)


def run_esc_tracking(out: Path) -> None:
    """Fig. 4 data: relay ESC gain and cost per iteration in paper cases 1-3 (``esc_tracking.csv``)."""
    from agents import Oracle, RelayESC
    from gfm_env.experiments.benchmark import policy_of, run

    best = _optima(out)
    rows = []
    for case in (1, 2, 3):
        esc = run(policy_of(RelayESC()), f"case{case}", 1)
        oracle = run(policy_of(Oracle(best)), f"case{case}", 1, observe_topology=True)
        for t in range(esc.J.shape[1]):
            rows.append({"case": case, "iteration": t, "mp": esc.mp[0, t], "J": esc.J[0, t],
                         "topology": esc.topology[0, t], "mp_oracle": oracle.mp[0, t], "J_oracle": oracle.J[0, t]})
    write_csv(out / "esc_tracking.csv", rows)


def run_fig5(out: Path) -> None:
    """Fig. 5 data: frequencies after tripping 26-28 with +20 % load (sustained), at the
    gain relay ESC settles on in S1 and at 0.0235 (``fig5.csv``)."""
    from gfm_env.scenarios import fig5_disturbance
    from gfm_env.simulator import get_system, simulate

    tracking = [r for r in read_csv(out / "esc_tracking.csv") if r["case"] == "1" and r["topology"] == "S1"]
    mp_esc = float(np.round(np.mean([float(r["mp"]) for r in tracking[-10:]]), 4))
    traj = simulate(get_system("S1"), fig5_disturbance(size=0.2), np.array([mp_esc, REFERENCE_MP]), t_end=10.0)
    rows = []
    for k, t in enumerate(traj.t):
        for b, mp in enumerate((mp_esc, REFERENCE_MP)):
            f = 60 * traj.dw_gfm[b, k]
            rows.append({"mp": mp, "t": float(t), "coi_hz": float(60 * traj.dw_coi[b, k]), "gfm_min_hz": float(f.min()),
                         "gfm_max_hz": float(f.max()), "gfm_mean_hz": float(f.mean()), "stable": bool(traj.stable[b])})
    write_csv(out / "fig5.csv", rows)


def run_rl_and_benchmark(out: Path, budget: Budget) -> None:
    """Train the SB3 baselines, then benchmark every agent (``benchmark.csv`` and traces)."""
    from gfm_env.experiments.benchmark import benchmark, hand_written_agents
    from gfm_env.experiments.training import ALGOS, train

    models = {}
    for algo, events in budget.train_events.items():
        hp = dict(budget.hyperparams.get(algo, {}))
        path = train(algo, "gfm_env/DroopTuningRandom-v0", events, seed=0, out_dir=out / "rl" / f"{algo}_s0",
                     n_envs=hp.pop("n_envs", None), eval_freq=max(events // 2, 16), hyperparams=hp)
        models[algo] = ALGOS[algo].load(path, device="cpu")
    rows, traces = benchmark({**hand_written_agents(), **models}, budget.scenarios, budget.seeds, best=_optima(out))
    write_csv(out / "benchmark_traces.csv", traces)
    write_csv(out / "benchmark.csv", rows)
    (out / "rl_budget.json").write_text(json.dumps(budget.train_events))


def _optima(out: Path) -> dict[str, float]:
    from agents.fixed import optima_from_sweep

    return optima_from_sweep(out / "sweep.csv")


# -- figures and report (read results only) ----------------------------------------------
def draw(out: Path) -> None:
    """All figures and ``report.md`` from the result files."""
    from gfm_env.figures import (
        plot_benchmark,
        plot_esc_tracking,
        plot_fig5,
        plot_sweep,
        write_benchmark_table,
    )

    plot_sweep(out / "sweep.csv", out / "fig3_cost_vs_droop.png")
    plot_esc_tracking(out / "esc_tracking.csv", out / "fig4_esc_tracking.png")
    plot_fig5(out / "fig5.csv", out / "fig5_frequency_response.png")
    write_benchmark_table(out / "benchmark.csv", out / "benchmark.md")
    plot_benchmark(out / "benchmark_traces.csv", out)
    write_report(out)


FIG5_NOTE = f"not reproduced: the inverter loop stays damped at {REFERENCE_MP} (ζ 0.20); see docs/calibration.md"


def write_report(out: Path) -> None:
    """``report.md``: the figures and each paper number beside ours."""
    best = _optima(out)
    sweep = read_csv(out / "sweep.csv")
    lines = ["# gfm_env reproduction report", "",
             "Model: `ModelConfig()` defaults (docs/calibration.md); event: +10 % load pulse 0-5 s, 10-s window; "
             f"cost on the SG centre-of-inertia frequency, references at mp = {REFERENCE_MP}.", "",
             "![Fig. 3](fig3_cost_vs_droop.png)", "", "| quantity | paper | ours | note |", "|---|---|---|---|"]
    for t in OPTIMA:
        J = [float(r["J"]) for r in sweep if r["scenario"] == t and float(r["mp"]) <= MP_RANGE[1]]
        note = "matches within 0.001" if abs(best[t] - OPTIMA[t]) <= 0.001 else (
            "differs: the optimum is set mainly by the unstated SG inertia scaling, and the cost is flat near "
            "its minimum (docs/calibration.md)")
        lines.append(f"| optimum {t} | ≈ {OPTIMA[t]} | {best[t]:.4f} | {note} |")
        lines.append(f"| J over {MP_RANGE[0]}-{MP_RANGE[1]}, {t} | {COST_LEVELS[t]} | {min(J):.1f}-{max(J):.1f} | "
                     f"ours is normalised at mp = {REFERENCE_MP} (J = 42 there); the paper's baseline is unstated |")
    order = best["S1"] <= best["S2"] <= best["S3"] and best["S1"] < best["S3"]
    lines.append(f"| optimum order | S1 < S2 < S3 | {'S1 <= S2 <= S3' if order else 'not ordered'} | |")
    tracking = read_csv(out / "esc_tracking.csv")
    for (case, topo), band in ESC_BANDS.items():
        mp = [float(r["mp"]) for r in tracking if int(r["case"]) == case and r["topology"] == topo][-10:]
        lines.append(f"| ESC band, case {case}, {topo} | {band} | {min(mp):.4f}-{max(mp):.4f} | relay step K = "
                     f"{0.1 * (MP_RANGE[1] - MP_RANGE[0]):.4f} pu (10 % of the range) |")
    fig5 = read_csv(out / "fig5.csv")
    for mp in sorted({r["mp"] for r in fig5}):
        late = [r for r in fig5 if r["mp"] == mp and float(r["t"]) >= 8.0]
        pp = max(float(r["gfm_max_hz"]) for r in late) - min(float(r["gfm_min_hz"]) for r in late)
        lines.append(f"| Fig. 5, mp = {mp}: GFM frequency spread over 8-10 s | "
                     f"{'sustained oscillation' if float(mp) == REFERENCE_MP else 'damped'} | {pp:.4f} Hz | "
                     f"{FIG5_NOTE if float(mp) == REFERENCE_MP else ''} |")
    lines += ["", "![Fig. 4](fig4_esc_tracking.png)", "", "![Fig. 5](fig5_frequency_response.png)", "",
              "## Agent benchmark (median [IQR] over seeds)", "",
              f"SB3 training budgets (events): {(out / 'rl_budget.json').read_text()}", "",
              (out / "benchmark.md").read_text(), "![benchmark](benchmark_droop_cost.png)", ""]
    tmp = out / "report.tmp"
    tmp.write_text("\n".join(lines))
    tmp.replace(out / "report.md")


def reproduce(out: Path = Path("results"), quick: bool = False, force: bool = False) -> Path:
    """Run every missing step, then draw the figures and the report; returns report.md."""
    budget = QUICK if quick else FULL
    out.mkdir(parents=True, exist_ok=True)
    steps: list[tuple[str, Callable[[], None], tuple[str, ...]]] = [
        ("Fig. 3 sweep", lambda: run_sweep(out, budget.sweep_step), ("sweep.csv",)),
        ("Fig. 4 ESC tracking", lambda: run_esc_tracking(out), ("esc_tracking.csv",)),
        ("Fig. 5 frequency response", lambda: run_fig5(out), ("fig5.csv",)),
        ("SB3 training and benchmark", lambda: run_rl_and_benchmark(out, budget),
         ("benchmark.csv", "benchmark_traces.csv", "rl_budget.json")),
    ]
    from tqdm import tqdm

    for name, step, files in tqdm(steps, desc="reproduce", unit="step"):
        if not force and all((out / f).exists() for f in files):
            logger.info("%s: results present, skipped", name)
            continue
        t0 = time.perf_counter()
        step()
        logger.info("%s: %.1f s", name, time.perf_counter() - t0)
    draw(out)
    return out / "report.md"
