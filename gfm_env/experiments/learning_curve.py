"""How many training events does each SB3 algorithm need to beat relay ESC's regret?

Scores every checkpoint of ``results/rl/<run>/checkpoints`` on unseen seeds (the
benchmark's seeds 1000+, which training never uses) next to relay ESC, and writes
``results/learning_curve.csv`` and ``results/learning_curve.png``. Command line
(``gfm-env learning-curve`` or ``python scripts/learning_curve.py``)::

    gfm-env learning-curve [--runs results/rl/*] [--seeds 10] [--scenarios random case1]
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="gfm-env learning-curve", description=__doc__.splitlines()[0])
    parser.add_argument("--runs", nargs="*", type=Path, default=sorted(Path("results/rl").glob("*")))
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--scenarios", nargs="*", default=["random", "case1", "case2", "case3"])
    parser.add_argument("--out", type=Path, default=Path("results"))
    args = parser.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from agents import Oracle, RelayESC
    from gfm_env.experiments.benchmark import best_gains, metrics, policy_of, run
    from gfm_env.experiments.training import ALGOS

    best = best_gains()
    rows = []
    for scenario in args.scenarios:
        oracle = run(policy_of(Oracle(best)), scenario, args.seeds, observe_topology=True)
        relay = np.median([m["cumulative_regret"] for m in metrics(run(policy_of(RelayESC()), scenario, args.seeds),
                                                                   oracle)])
        rows.append({"algo": "relay_esc", "scenario": scenario, "events": 0, "median_regret": relay})
        for run_dir in args.runs:
            algo = run_dir.name.split("_")[0]
            for ckpt in sorted((run_dir / "checkpoints").glob("*_steps.zip"),
                               key=lambda p: int(re.findall(r"(\d+)_steps", p.name)[0])):
                model = ALGOS[algo].load(ckpt, device="cpu")
                trace = run(policy_of(model), scenario, args.seeds)
                regret = np.median([m["cumulative_regret"] for m in metrics(trace, oracle)])
                rows.append({"algo": algo, "scenario": scenario, "events": model.num_timesteps,
                             "median_regret": float(regret)})
                print(f"{scenario:7} {algo:4} {model.num_timesteps:6d} events: regret {regret:8.1f} "
                      f"(relay ESC {relay:.1f})")
    from gfm_env.results import write_csv

    write_csv(args.out / "learning_curve.csv", rows)
    fig, axes = plt.subplots(1, len(args.scenarios), figsize=(4 * len(args.scenarios), 3.2), squeeze=False)
    for ax, scenario in zip(axes[0], args.scenarios):
        sel = [r for r in rows if r["scenario"] == scenario]
        for algo in dict.fromkeys(r["algo"] for r in sel if r["algo"] != "relay_esc"):
            pts = [(r["events"], r["median_regret"]) for r in sel if r["algo"] == algo]
            ax.plot(*zip(*pts), "o-", label=algo)
        ax.axhline([r["median_regret"] for r in sel if r["algo"] == "relay_esc"][0], color="k", ls="--",
                   label="relay ESC")
        ax.set_title(scenario)
        ax.set_xlabel("training events")
        ax.set_ylabel("median cumulative regret")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out / "learning_curve.png", dpi=110)
