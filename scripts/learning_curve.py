"""Thin entry point: `python scripts/learning_curve.py --help` (the same as `gfm-env learning-curve`).

The job itself is :mod:`gfm_env.experiments.learning_curve`.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, batched work

from gfm_env.experiments.learning_curve import main

if __name__ == "__main__":
    main()
