"""Thin entry point: `python scripts/calibrate.py --help` (the same as `gfm-env calibrate`).

The job itself is :mod:`gfm_env.experiments.calibrate`.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, batched work

from gfm_env.experiments.calibrate import main

if __name__ == "__main__":
    main()
