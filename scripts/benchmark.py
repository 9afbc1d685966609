"""Benchmark every agent on the same seeded event lists (paper cases 1-3, random mode).

Writes ``results/benchmark.csv`` (agent x scenario x seed), ``results/benchmark_traces.csv``
(per event), ``results/benchmark.md`` (medians and IQRs) and ``results/benchmark_*.png``.
Usage::

    python scripts/benchmark.py [--seeds 10] [--models ppo=results/rl/.../final.zip ...]
    python scripts/benchmark.py --plot-only
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--events", type=int, default=60)
    parser.add_argument("--scenarios", nargs="*", default=["case1", "case2", "case3", "random"])
    parser.add_argument("--models", nargs="*", default=[], help="name=path of SB3 models to include")
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument("--plot-only", action="store_true")
    args = parser.parse_args()
    from gfm_env.figures import plot_benchmark, write_benchmark_table
    from gfm_env.results import write_csv

    if not args.plot_only:
        from agents.benchmark import benchmark, best_gains, hand_written_agents
        from agents.training import ALGOS

        best = best_gains()
        agents = hand_written_agents()
        for spec in args.models:
            name, path = spec.split("=", 1)
            agents[name] = ALGOS[name.split("_")[0]].load(path, device="cpu")
        rows, traces = benchmark(agents, args.scenarios, args.seeds, args.events, best)
        args.out.mkdir(parents=True, exist_ok=True)
        write_csv(args.out / "benchmark.csv", rows)
        write_csv(args.out / "benchmark_traces.csv", traces)
        (args.out / "benchmark_oracle.json").write_text(json.dumps(best, indent=2))
    write_benchmark_table(args.out / "benchmark.csv", args.out / "benchmark.md")
    plot_benchmark(args.out / "benchmark_traces.csv", args.out)
    print((args.out / "benchmark.md").read_text())


if __name__ == "__main__":
    main()
