"""Thin entry point: `python scripts/bench_scale.py --help` (the same as `gfm-env scale`).

The job itself is :mod:`gfm_env.experiments.bench_scale`.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, batched work

from gfm_env.experiments.bench_scale import main

if __name__ == "__main__":
    main()
