"""Train a Stable-Baselines3 baseline on a DroopTuning env (one timestep = one event).

Usage::

    python scripts/train.py --algo ppo --timesteps 20000 [--env gfm_env/DroopTuningRandom-v0] [--seed 0]

Writes ``results/rl/<algo>_<env>_s<seed>/`` (checkpoints, best model, monitor.csv, final.zip);
rerunning the same command resumes an interrupted run from its newest checkpoint.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
from pathlib import Path


def main() -> None:
    from agents.training import ALGOS, train

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=sorted(ALGOS), default="ppo")
    parser.add_argument("--env", default="gfm_env/DroopTuningRandom-v0")
    parser.add_argument("--timesteps", type=int, default=20_000, help="training events")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=int, default=None)
    parser.add_argument("--eval-freq", type=int, default=2_000, help="events between evaluations/checkpoints")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    out = args.out or Path("results/rl") / f"{args.algo}_{args.env.split('/')[-1]}_s{args.seed}"
    path = train(args.algo, args.env, args.timesteps, args.seed, out, n_envs=args.n_envs, eval_freq=args.eval_freq)
    print(f"model -> {path}")


if __name__ == "__main__":
    main()
