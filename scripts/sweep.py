"""Thin entry point: `python scripts/sweep.py --help` (the same as `gfm-env sweep`).

The job itself is :mod:`gfm_env.experiments.sweep`.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, batched work

from gfm_env.experiments.sweep import main

if __name__ == "__main__":
    main()
