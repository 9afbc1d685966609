"""The ``gfm-env`` command: ``gfm-env reproduce [--quick]`` and one subcommand per job.

Every subcommand is the ``main(argv)`` of a module of :mod:`gfm_env.experiments`, so the
command works the same from a wheel as from the repository. BLAS is held to one thread
for the whole command (the numpy work is small matrices; the kernel has its own threads).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from pathlib import Path


def require_positive(parser: argparse.ArgumentParser, args: argparse.Namespace, *flags: str) -> None:
    """Exit through ``parser.error`` naming the first of ``flags`` (attribute names) that was
    given and is not a positive integer; flags left at None are skipped."""
    for flag in flags:
        value = getattr(args, flag)
        if value is not None and value < 1:
            parser.error(f"--{flag.replace('_', '-')} must be a positive integer, got {value}")


#: Subcommand -> module of gfm_env.experiments whose main(argv) runs it.
JOBS = {"sweep": "sweep", "calibrate": "calibrate", "train": "training", "bench": "bench_sim",
        "benchmark": "benchmark", "tune": "tune", "scale": "bench_scale",
        "spatial": "spatial"}


def reproduce_main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(prog="gfm-env reproduce",
                                     description="Fig. 3-5, the agent benchmark and report.md under --out")
    parser.add_argument("--quick", action="store_true", help="smoke run (about a minute)")
    parser.add_argument("--force", action="store_true", help="redo steps whose results exist")
    parser.add_argument("--out", type=Path, default=Path("results"))
    from gfm_env import executor as executors
    from gfm_env.experiments.benchmark import DEFAULT_JOBS

    executors.add_arguments(parser, jobs=DEFAULT_JOBS)
    args = parser.parse_args(argv)
    from gfm_env.experiments.reproduce import reproduce

    with executors.from_args(parser, args) as executor:
        report = reproduce(args.out, quick=args.quick, force=args.force, executor=executor)
    print(f"report -> {report}")


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    commands = ["reproduce", *JOBS]
    if not argv or argv[0] not in commands:
        parser = argparse.ArgumentParser(prog="gfm-env", description="Reproduce the paper (gfm-env reproduce "
                                         "[--quick]), or run one job; each subcommand takes --help.")
        parser.add_argument("command", choices=commands)
        parser.parse_args(argv[:1])  # prints usage and exits
        return
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        if argv[0] == "reproduce":
            reproduce_main(argv[1:])
        else:
            importlib.import_module(f"gfm_env.experiments.{JOBS[argv[0]]}").main(argv[1:])


if __name__ == "__main__":
    main()
