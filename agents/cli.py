"""The ``gfm-env`` command: ``gfm-env reproduce [--quick]`` and the individual jobs."""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import logging
import runpy
import sys
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
JOBS = {"sweep": "sweep.py", "calibrate": "calibrate.py", "train": "train.py", "bench": "bench_sim.py",
        "benchmark": "benchmark.py", "learning-curve": "learning_curve.py"}


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in JOBS:  # delegate to the thin script of that job
        sys.argv = [JOBS[argv[0]], *argv[1:]]
        runpy.run_path(str(SCRIPTS / JOBS[argv[0]]), run_name="__main__")
        return
    parser = argparse.ArgumentParser(prog="gfm-env", description="Reproduce the paper, or run one job: "
                                     + ", ".join(JOBS) + " (each takes --help).")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("reproduce", help="Fig. 3-5, the agent benchmark and report.md under results/")
    rep.add_argument("--quick", action="store_true", help="smoke run (under 2 minutes)")
    rep.add_argument("--force", action="store_true", help="redo steps whose results exist")
    rep.add_argument("--out", type=Path, default=Path("results"))
    for job in JOBS:
        sub.add_parser(job, help=f"scripts/{JOBS[job]}")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    from agents.reproduce import reproduce

    report = reproduce(args.out, quick=args.quick, force=args.force)
    print(f"report -> {report}")


if __name__ == "__main__":
    main()
