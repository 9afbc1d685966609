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

#: Subcommand -> module of gfm_env.experiments whose main(argv) runs it.
JOBS = {"reproduce": "reproduce", "sweep": "sweep", "calibrate": "calibrate", "train": "training",
        "bench": "bench_sim", "benchmark": "benchmark", "tune": "tune", "scale": "bench_scale", "spatial": "spatial",
        "weights": "weights"}


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    commands = list(JOBS)
    if not argv or argv[0] not in commands:
        parser = argparse.ArgumentParser(prog="gfm-env", description="Reproduce the paper (gfm-env reproduce "
                                         "[--quick]), or run one job; each subcommand takes --help.")
        parser.add_argument("command", choices=commands)
        parser.parse_args(argv[:1])  # prints usage and exits
        return
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        importlib.import_module(f"gfm_env.experiments.{JOBS[argv[0]]}").main(argv[1:])


if __name__ == "__main__":
    main()
