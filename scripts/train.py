"""Train a Stable-Baselines3 baseline on a DroopTuning env (one timestep = one event).

Usage (the same as ``gfm-env train``)::

    python scripts/train.py --algo ppo --timesteps 20000 [--env gfm_env/DroopTuningRandom-v2] [--seed 0]

Writes ``results/rl/<algo>_<env>_s<seed>/`` (checkpoints, best model, monitor.csv, final.zip);
rerunning the same command resumes an interrupted run from its newest intact checkpoint and
never retrains a finished one. The job itself is :mod:`gfm_env.experiments.training`.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, batched work

from gfm_env.experiments.training import main

if __name__ == "__main__":
    main()
