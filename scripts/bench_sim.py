"""Thin entry point: `python scripts/bench_sim.py --help` (the same as `gfm-env bench`).

The job itself is :mod:`gfm_env.experiments.bench_sim`.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, batched work

from gfm_env.experiments.bench_sim import main

if __name__ == "__main__":
    main()
