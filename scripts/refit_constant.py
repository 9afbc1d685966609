"""The v3 baseline re-fitted on a tuner's budget of training events, and the tracked rows re-scored against it.

A measurement for issue 30 (docs/constant_refit.md), outside the stamped benchmark: the v3
headline's tuned constant (0.00742 pu) was fitted on 600 training events, where every tuner's
search spent 11,200. This script

1. scores a grid of constant gains on the first ``--lanes`` training episodes of the
   benchmark's own stream (``protocol.fit_plans``: lanes 0, 1, ... of the random mode, 60
   events each; 200 lanes = 12,000 events), with the benchmark's oracle (``CostTable``:
   the J the env charges);
2. fits the constant (the lowest total J on the gains, refined by a parabola
   through the grid's three best points), with a bootstrap over lanes (the interval of the
   fitted gain and of its mean J per event), and the fit on the first n lanes for growing n
   (how many events it takes to settle);
3. scores that constant on the 30 random evaluation lists and the paper cases' lists, and
   re-scores every row of the tracked ``benchmarks/v3/episodes.csv`` against it (IQM and
   P(better) with the report's two-level bootstrap). The rows' raw ΣJ do not change; only
   the baseline does. As a check that the lists are the benchmark's, the old constant is
   scored on them too and must give the tracked ΣJ.

Usage::

    python scripts/refit_constant.py [--lanes 200] [--jobs 2] [--out results/refit]

Writes ``fit.csv``, ``settling.csv`` and ``rescored.csv`` under ``--out`` and prints them.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
TRACKED = ROOT / "benchmarks" / "v3"
#: The constant gains scored on the training lanes [pu]: 0.001 apart over where every
#: per-lane optimum of the 600-event fit and of the evaluation lists fell.
GAINS = np.round(np.arange(0.005, 0.0131, 0.001), 6)
REPS = 2_000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lanes", type=int, default=200, help="training episodes of 60 events (>= 187: 11,200)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "refit")
    args = parser.parse_args()
    if args.lanes < 2:
        parser.error(f"--lanes must be an integer >= 2, got {args.lanes}")
    from gfm_env.executor import LocalExecutor
    from gfm_env.experiments.fits import fitted_gain
    from gfm_env.experiments.oracle import CostTable
    from gfm_env.experiments.protocol import FULL, evaluation_lists, fit_plans, scenario_config
    from gfm_env.experiments.statistics import replicated_estimates, score_matrix

    def vertex(gains: np.ndarray, totals: np.ndarray) -> float:  # the benchmark's own fit
        return float(fitted_gain(gains, totals))

    args.out.mkdir(parents=True, exist_ok=True)
    budget = dataclasses.replace(FULL, fit_lists=args.lanes)
    cfg = scenario_config("random", budget.n_events)
    started = time.perf_counter()
    with LocalExecutor(jobs=args.jobs) as executor:
        table = CostTable(cfg, args.out / "oracle_cache", executor=executor)
        lanes = fit_plans(budget)
        events = [e for plan in lanes for e in plan]
        J = table.cost((e, float(g)) for e in events for g in GAINS).reshape(len(lanes), budget.n_events, len(GAINS))
        table.save()
        per_lane = J.sum(axis=1)  # (lanes, gains)
        topo = np.array([[e.topology for e in plan] for plan in lanes])  # (lanes, events)
        topologies = sorted(set(topo.ravel()))
        per_lane_t = {t: np.where((topo == t)[..., None], J, 0.0).sum(axis=1) for t in topologies}
        old = float(pd.read_csv(TRACKED / "constants.csv").query("name == 'tuned_constant'")["mp"].iloc[0])
        fit = vertex(GAINS, per_lane.sum(axis=0))
        rng = np.random.default_rng(0)
        boot = [vertex(GAINS, per_lane[rng.integers(len(lanes), size=len(lanes))].sum(axis=0)) for _ in range(REPS)]
        lo, hi = np.percentile(boot, [2.5, 97.5])
        by_topology = {}
        for t in topologies:
            b = [vertex(GAINS, per_lane_t[t][rng.integers(len(lanes), size=len(lanes))].sum(axis=0))
                 for _ in range(REPS)]
            by_topology[t] = (vertex(GAINS, per_lane_t[t].sum(axis=0)), *np.percentile(b, [2.5, 97.5]),
                              int((topo == t).sum()))
        # the fitted constant on the training lanes; it and the old one on the evaluation lists
        train = table.cost((e, fit) for e in events).reshape(len(lanes), budget.n_events).sum(axis=1)
        lists = evaluation_lists(FULL)
        scored = {(s, seed): table.cost((e, g) for e in plan for g in (fit, old)).reshape(-1, 2).sum(axis=0)
                  for s, plans in lists.items() for seed, plan in plans.items()}
        scored_t = {(s, seed): table.cost((e, by_topology[e.topology][0]) for e in plan).sum()
                    for s, plans in lists.items() for seed, plan in plans.items()}
        table.save()
    seconds = time.perf_counter() - started
    fit_rows = [{"name": "topology_constant", "topology": t, "mp": m, "mp_ci_low": a, "mp_ci_high": b,
                 "events": n} for t, (m, a, b, n) in by_topology.items()]
    fit_row = {"lanes": len(lanes), "events": len(events), "mp": fit, "mp_ci_low": lo, "mp_ci_high": hi,
               "J_mean_train": float(train.sum() / len(events)),
               **dict(zip(("J_mean_train_ci_low", "J_mean_train_ci_high"), np.percentile(
                   [train[rng.integers(len(lanes), size=len(lanes))].sum() / len(events) for _ in range(REPS)],
                   [2.5, 97.5]))),
               "old_mp": old, "simulations": table.n_simulated, "seconds": round(seconds, 1)}
    settling = []
    for n in sorted({10, 20, 40, 80, 120, 160, len(lanes)} & set(range(1, len(lanes) + 1))):
        b = [vertex(GAINS, per_lane[rng.integers(n, size=n)].sum(axis=0)) for _ in range(REPS)]
        settling.append({"lanes": n, "events": n * budget.n_events, "mp": vertex(GAINS, per_lane[:n].sum(axis=0)),
                         "ci_half_width": float(np.diff(np.percentile(b, [2.5, 97.5]))[0] / 2)})
    # the tracked rows against the new constant
    frame = pd.read_csv(TRACKED / "episodes.csv")
    tracked_old = frame[frame.agent == "tuned_constant"].set_index(["scenario", "list_seed"])["J_total"]
    check = max(abs(scored[k][1] - tracked_old[k]) / tracked_old[k] for k in scored)
    new_base = pd.Series({k: v[0] for k, v in scored.items()})
    frame["vs_refit"] = frame.J_total - new_base.reindex(pd.MultiIndex.from_frame(frame[["scenario", "list_seed"]])
                                                         ).to_numpy()
    rows = []
    refit_t = pd.Series(scored_t)
    extra = frame[frame.agent == "topology_constant"].copy()
    keys = pd.MultiIndex.from_frame(extra[["scenario", "list_seed"]])
    extra["agent"], extra["J_total"] = "topology_constant_refit", refit_t.reindex(keys).to_numpy()
    extra["mean_gain"] = np.nan  # played per topology: fit_topology.csv has the gains
    extra["vs_refit"] = extra.J_total - new_base.reindex(keys).to_numpy()
    frame = pd.concat([frame, extra], ignore_index=True)
    for (agent, events_, final, cold, scenario), g in frame.groupby(["agent", "train_events", "final", "cold",
                                                                     "scenario"], sort=False):
        est = replicated_estimates(score_matrix(g, "vs_refit"))
        rows.append({"agent": agent, "train_events": events_, "final": final, "cold": cold, "scenario": scenario,
                     **{k: est[k] for k in ("iqm", "ci_low", "ci_high", "p_better", "p_ci_low", "p_ci_high",
                                            "n_runs", "n_tasks")}, "mean_gain": float(g.mean_gain.mean())})
    for name, data in (("fit.csv", [fit_row]), ("fit_topology.csv", fit_rows), ("settling.csv", settling),
                       ("rescored.csv", rows)):
        with open(args.out / name, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(data[0]))
            w.writeheader()
            w.writerows(data)
    (args.out / "run.json").write_text(json.dumps({"lanes": args.lanes, "gains": GAINS.tolist(), "reps": REPS,
                                                   "old_constant_check_rel": check, "seconds": seconds}) + "\n")
    print(json.dumps(fit_row, indent=1))
    print(pd.DataFrame(fit_rows).to_string(index=False))
    print(f"old constant on the lists against the tracked ΣJ: max relative difference {check:.1e}")
    print(pd.DataFrame(settling).to_string(index=False))
    out = pd.DataFrame(rows)
    print(out[out.scenario == "random"].sort_values("iqm").to_string(index=False, float_format="%.4g"))
    print(out[out.scenario != "random"].pivot_table(index=["agent", "train_events", "cold"], columns="scenario",
                                                    values="iqm", sort=False).to_string(float_format="%.1f"))


if __name__ == "__main__":
    main()
