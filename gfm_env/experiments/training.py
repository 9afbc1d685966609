"""Train Stable-Baselines3 baselines on the DroopTuning environments.

Hyperparameters live in ``agents/hyperparams/<algo>.yml`` (shipped as package data),
keyed by env id in the rl-baselines3-zoo layout, so ``python -m rl_zoo3.train`` reads the
same files unchanged. The zoo keys ``n_timesteps``, ``n_envs``, ``policy``,
``noise_type``/``noise_std`` and ``policy_kwargs`` (a string) mean what they mean there;
every other key goes to the algorithm. One timestep is one disturbance event. Runs write
under ``out_dir``: ``checkpoints/`` (an interrupted run resumes from the newest),
``best/`` (EvalCallback), ``monitor.csv`` (with the cost terms) and ``final.zip``.

Command line (``gfm-env train`` or ``python scripts/train.py``)::

    gfm-env train --algo ppo [--timesteps 20000] [--env gfm_env/DroopTuningRandom-v0] [--seed 0]
"""

from __future__ import annotations

import argparse
import logging
import re
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecMonitor

from agents.sb3 import BatchedVecEnv
from gfm_env import ENV_IDS

logger = logging.getLogger(__name__)

ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC, "td3": TD3, "a2c": A2C, "ddpg": DDPG}
#: The zoo-layout YAML files, one per algorithm (package data of ``agents``).
HYPERPARAMS = resources.files("agents") / "hyperparams"
#: Zoo keys that configure the run rather than the algorithm.
RUN_KEYS = ("n_timesteps", "n_envs", "policy", "noise_type", "noise_std")
INFO_KEYWORDS = ("J", "mp", "E_avg_norm", "R_mean_norm", "R_max_norm", "F_final_norm", "stable")


def load_hyperparams(algo: str, env_id: str) -> dict[str, Any]:
    """The YAML entry of ``env_id`` for ``algo`` (a copy)."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {algo!r}")
    path = HYPERPARAMS / f"{algo}.yml"
    table = yaml.safe_load(path.read_text())
    if env_id not in table:
        raise ValueError(f"no {algo} hyperparameters for {env_id!r} in {path.name}; have {sorted(table)}")
    return dict(table[env_id])


def env_kwargs_of(env_id: str, **overrides: Any) -> dict[str, Any]:
    if env_id not in ENV_IDS:
        raise ValueError(f"env_id must be one of {sorted(ENV_IDS)}, got {env_id!r}")
    return {**ENV_IDS[env_id], **overrides}


def _model(algo: str, env: Any, hp: dict[str, Any], seed: int) -> BaseAlgorithm:
    hp = dict(hp)
    hp.pop("n_envs", None)
    hp.pop("n_timesteps", None)
    policy = hp.pop("policy", "MlpPolicy")
    if "policy_kwargs" in hp and isinstance(hp["policy_kwargs"], str):
        hp["policy_kwargs"] = eval(hp["policy_kwargs"], {"__builtins__": {}, "dict": dict})  # zoo convention
    if "n_steps" in hp and "batch_size" in hp:  # keep PPO's minibatch a divisor of the rollout when n_envs changes
        rollout = hp["n_steps"] * env.num_envs
        hp["batch_size"] = min(hp["batch_size"], rollout)
        while rollout % hp["batch_size"]:
            hp["batch_size"] -= 1
    noise_type, noise_std = hp.pop("noise_type", None), hp.pop("noise_std", 0.1)
    if noise_type == "normal":
        n = env.action_space.shape[0]
        hp["action_noise"] = NormalActionNoise(np.zeros(n), noise_std * np.ones(n))
    return ALGOS[algo](policy, env, seed=seed, verbose=0, device="cpu", **hp)


def _latest_checkpoint(folder: Path) -> Path | None:
    found = sorted(folder.glob("*_steps.zip"), key=lambda p: int(re.findall(r"(\d+)_steps", p.name)[0]))
    return found[-1] if found else None


def train(algo: str, env_id: str = "gfm_env/DroopTuningRandom-v0", timesteps: int | None = None, seed: int = 0,
          out_dir: Path = Path("results/rl"), n_envs: int | None = None, eval_freq: int = 2_000,
          progress: bool = True, hyperparams: dict[str, Any] | None = None, **env_overrides: Any) -> Path:
    """Train (or resume) one SB3 baseline; returns the path of the final model.

    Args:
        algo: ``ppo``, ``sac``, ``td3``, ``a2c`` or ``ddpg``.
        env_id: Registered id to train on (its kwargs, plus ``env_overrides``).
        timesteps: Training events in total (a resumed run trains the remainder); default
            the YAML's ``n_timesteps``.
        seed: Seed of the model and of the training events.
        out_dir: Run folder.
        n_envs: Parallel environments (default from the YAML).
        eval_freq: Events between evaluations.
        progress: Show a progress bar.
        hyperparams: Entries that replace the YAML's (e.g. a shorter ``n_steps``).
        **env_overrides: Env arguments on top of the id's registered ones.
    """
    hp = {**load_hyperparams(algo, env_id), **(hyperparams or {})}
    timesteps = int(hp["n_timesteps"]) if timesteps is None else timesteps
    if not (isinstance(timesteps, int) and timesteps > 0):
        raise ValueError(f"timesteps must be a positive integer, got {timesteps!r}")
    n_envs = int(n_envs or hp.get("n_envs", 8))
    kwargs = env_kwargs_of(env_id, **env_overrides)
    out_dir.mkdir(parents=True, exist_ok=True)
    env = VecMonitor(BatchedVecEnv(n_envs, **kwargs), str(out_dir / "monitor.csv"), info_keywords=INFO_KEYWORDS)
    env.seed(seed)
    eval_env = VecMonitor(BatchedVecEnv(2, **kwargs))
    eval_env.seed(10_000 + seed)
    ckpt_dir = out_dir / "checkpoints"
    latest = _latest_checkpoint(ckpt_dir) if ckpt_dir.exists() else None
    if latest is not None:
        model = ALGOS[algo].load(latest, env=env, device="cpu")
        logger.info("resuming %s from %s (%d events done)", algo, latest.name, model.num_timesteps)
    else:
        model = _model(algo, env, hp, seed)
    remaining = timesteps - model.num_timesteps
    if remaining > 0:
        callbacks = [
            CheckpointCallback(save_freq=max(1, eval_freq // n_envs), save_path=str(ckpt_dir), name_prefix=algo),
            EvalCallback(eval_env, n_eval_episodes=2, eval_freq=max(1, eval_freq // n_envs),
                         best_model_save_path=str(out_dir / "best"), log_path=str(out_dir / "eval"), verbose=0),
        ]
        model.learn(remaining, callback=CallbackList(callbacks), reset_num_timesteps=latest is None,
                    progress_bar=progress)
    final = out_dir / "final.zip"
    model.save(final)
    return final


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="gfm-env train", description="Train a Stable-Baselines3 baseline on a "
                                     "DroopTuning env (one timestep = one event); rerunning resumes.")
    parser.add_argument("--algo", choices=sorted(ALGOS), default="ppo")
    parser.add_argument("--env", default="gfm_env/DroopTuningRandom-v0", choices=sorted(ENV_IDS))
    parser.add_argument("--timesteps", type=int, default=None, help="training events (default: the YAML's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=int, default=None)
    parser.add_argument("--eval-freq", type=int, default=2_000, help="events between evaluations/checkpoints")
    parser.add_argument("--out", type=Path, default=None, help="run folder (default results/rl/<algo>_<env>_s<seed>)")
    args = parser.parse_args(argv)
    if args.timesteps is not None and args.timesteps <= 0:
        parser.error(f"--timesteps must be a positive integer, got {args.timesteps}")
    out = args.out or Path("results/rl") / f"{args.algo}_{args.env.split('/')[-1]}_s{args.seed}"
    path = train(args.algo, args.env, args.timesteps, args.seed, out, n_envs=args.n_envs, eval_freq=args.eval_freq)
    print(f"model -> {path}")
