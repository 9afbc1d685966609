"""Thin entry point: `python scripts/benchmark.py --help` (the same as `gfm-env benchmark`).

The job itself is :mod:`gfm_env.experiments.benchmark`.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, batched work

from gfm_env.experiments.benchmark import main

if __name__ == "__main__":
    main()
