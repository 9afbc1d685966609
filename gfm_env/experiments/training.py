"""Train Stable-Baselines3 baselines on the DroopTuning environments.

Hyperparameters live in ``agents/hyperparams/<algo>.yml`` (shipped as package data),
keyed by env id in the rl-baselines3-zoo layout, so ``python -m rl_zoo3.train`` reads the
same files unchanged. The zoo keys ``n_timesteps``, ``n_envs``, ``policy``,
``noise_type``/``noise_std`` and ``policy_kwargs`` (a string) mean what they mean there;
every other key goes to the algorithm. One timestep is one disturbance event. Runs write
under ``out_dir``: ``checkpoints/`` (an interrupted run resumes from the newest),
``best/`` (EvalCallback), ``monitor.csv`` (with the cost terms) and ``final.zip``; every
checkpoint and the final model carry a provenance stamp (:mod:`gfm_env.provenance`), so
rerunning resumes only a run made with the same settings, bit for bit as if it had not been
interrupted (:mod:`gfm_env.experiments.checkpoints`), and never retrains a finished one.

Command line (``gfm-env train`` or ``python scripts/train.py``)::

    gfm-env train --algo ppo [--timesteps 20000] [--env gfm_env/DroopTuningRandom-v3] [--seed 0]
"""

from __future__ import annotations

import argparse
import logging
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecMonitor

from agents.sb3 import BatchedVecEnv
from gfm_env import ENV_IDS
from gfm_env.config import make_config
from gfm_env.experiments.checkpoints import (
    StampedCheckpoint,
    checkpoints,
    model_hash,
    resume_point,
    save_checkpoint,
    set_aside,
    truncate_lines,
)
from gfm_env.provenance import content_hash, make_stamp, seal, sidecar, status, up_to_date

logger = logging.getLogger(__name__)

ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC, "td3": TD3, "a2c": A2C, "ddpg": DDPG}
#: The zoo-layout YAML files, one per algorithm (package data of ``agents``).
HYPERPARAMS = resources.files("agents") / "hyperparams"
#: Zoo keys that configure the run rather than the algorithm.
RUN_KEYS = ("n_timesteps", "n_envs", "policy", "noise_type", "noise_std")
DEFAULT_ENV = "gfm_env/DroopTuningRandom-v3"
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


def run_stamps(algo: str, env_id: str, timesteps: int, seed: int, n_envs: int, hp: dict[str, Any],
               env_kwargs: dict[str, Any], checkpoint_every: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(final, checkpoint)`` stamps of a training run. Both name the algorithm, the env
    (id and arguments), the seed and ``n_envs``; the final model's adds the budget in
    events, the checkpoint spacing (the learning curve's points) and the hyperparameters as
    given, the checkpoints' the hyperparameters without ``n_timesteps``. So a larger budget
    resumes from the checkpoints of a shorter run with the same settings (the YAMLs'
    schedules are constant), while anything else starts afresh."""
    fields = {"algo": algo, "env_id": env_id, "seed": seed, "n_envs": n_envs}
    config = make_config(**env_kwargs)
    final = make_stamp("train", code=(train,), budget_events=timesteps, checkpoint_every=checkpoint_every,
                       config_hash=content_hash(hp, config), **fields)
    hp = {k: v for k, v in hp.items() if k != "n_timesteps"}
    return final, make_stamp("train-checkpoint", code=(train,), config_hash=content_hash(hp, config), **fields)


def train(algo: str, env_id: str = DEFAULT_ENV, timesteps: int | None = None, seed: int = 0,
          out_dir: Path = Path("results/rl"), n_envs: int | None = None, eval_freq: int = 2_000,
          progress: bool = True, hyperparams: dict[str, Any] | None = None, checkpoint_every: int | None = None,
          **env_overrides: Any) -> Path:
    """Train (or resume, or reuse) one SB3 baseline; returns the path of the final model.

    Safe to rerun: a finished run (``final.zip`` sealed with the same stamp) is returned
    as it is; an interrupted one resumes from its newest intact checkpoint (older ones if
    that is truncated), with the replay buffer of SAC/TD3/DDPG, and the monitor log cut
    back to that checkpoint and appended to; a run folder made with other settings is
    started afresh. A resumed run is the uninterrupted run, bit for bit: the checkpoint
    holds the lanes' and the generators' states too (:mod:`gfm_env.experiments.checkpoints`);
    one written without them is not resumed (the run starts afresh, saying so). The final
    model's seal records :func:`~gfm_env.experiments.checkpoints.model_hash`.

    Args:
        algo: ``ppo``, ``sac``, ``td3``, ``a2c`` or ``ddpg``.
        env_id: Registered id to train on (its kwargs, plus ``env_overrides``).
        timesteps: Training events in total; default the YAML's ``n_timesteps``.
        seed: Seed of the model and of the training events.
        out_dir: Run folder.
        n_envs: Parallel environments (default from the YAML).
        eval_freq: Events between SB3 evaluations (``EvalCallback``, 2 episodes); 0: none.
        progress: Show a progress bar.
        hyperparams: Entries that replace the YAML's (e.g. a shorter ``n_steps``).
        checkpoint_every: Events between checkpoints (default ``eval_freq``, or 2,000).
        **env_overrides: Env arguments on top of the id's registered ones.
    """
    hp = {**load_hyperparams(algo, env_id), **(hyperparams or {})}
    timesteps = int(hp["n_timesteps"]) if timesteps is None else timesteps
    if not (isinstance(timesteps, int) and timesteps > 0):
        raise ValueError(f"timesteps must be a positive integer, got {timesteps!r}")
    n_envs = int(n_envs or hp.get("n_envs", 8))
    checkpoint_every = int(checkpoint_every or eval_freq or 2_000)
    if checkpoint_every <= 0:
        raise ValueError(f"checkpoint_every must be a positive integer, got {checkpoint_every!r}")
    kwargs = env_kwargs_of(env_id, **env_overrides)
    stamp, ckpt_stamp = run_stamps(algo, env_id, timesteps, seed, n_envs, hp, kwargs, checkpoint_every)
    final = out_dir / "final.zip"
    ckpt_dir = out_dir / "checkpoints"
    if up_to_date(final, stamp, f"the {algo} run in {out_dir}"):
        bad = [(events, path) for events, path in checkpoints(ckpt_dir) if status(path, ckpt_stamp) != "ok"]
        if not bad:
            logger.info("%s: finished run found, not retrained", out_dir)
            return final
        # A learning-curve point is damaged: retrain from the last intact checkpoint before it.
        first = min(events for events, _ in bad)
        logger.warning("%s: checkpoint %s is %s; retraining from the last intact checkpoint before it", out_dir,
                       bad[0][1].name, status(bad[0][1], ckpt_stamp))
        set_aside(ckpt_dir, [final] + [f for f in ckpt_dir.iterdir() if f.is_file()
                                       and (m := re.search(r"_(\d+)_steps\.", f.name)) and int(m.group(1)) >= first])
    out_dir.mkdir(parents=True, exist_ok=True)
    monitor = out_dir / "monitor.csv"
    env = VecMonitor(BatchedVecEnv(n_envs, **kwargs), info_keywords=INFO_KEYWORDS)
    env.seed(seed)
    resumed = resume_point(ALGOS[algo], ckpt_dir, ckpt_stamp, env)
    if resumed is not None:
        model, record = resumed
        truncate_lines(monitor, int(record.get("monitor_lines", 0)))
        logger.info("resuming %s from %d events", out_dir, model.num_timesteps)
    else:
        # The untrained policy (0 events) is the same model whenever the run starts afresh
        # (same seed, same init): an intact one of this run is kept, everything else set aside.
        untrained = [p for events, p in checkpoints(ckpt_dir) if events == 0 and status(p, ckpt_stamp) == "ok"]
        keep = {f for p in untrained for f in (p, sidecar(p))}
        set_aside(ckpt_dir, [f for f in ckpt_dir.iterdir() if f.is_file() and f not in keep]
                  if ckpt_dir.exists() else None)
        model = _model(algo, env, hp, seed)
        if not untrained:
            save_checkpoint(model, ckpt_dir, algo, ckpt_stamp, monitor)
    env.results_writer = ResultsWriter(str(monitor), header={"t_start": env.t_start, "env_id": env_id},
                                       extra_keys=INFO_KEYWORDS, override_existing=resumed is None)
    remaining = timesteps - model.num_timesteps
    if remaining > 0:
        callbacks: list[BaseCallback] = [StampedCheckpoint(checkpoint_every, ckpt_dir, algo, ckpt_stamp, monitor)]
        if eval_freq:
            eval_env = VecMonitor(BatchedVecEnv(2, **kwargs))
            eval_env.seed(10_000 + seed)
            callbacks.append(EvalCallback(eval_env, n_eval_episodes=2, eval_freq=max(1, eval_freq // n_envs),
                                          best_model_save_path=str(out_dir / "best"), log_path=str(out_dir / "eval"),
                                          verbose=0))
        model.learn(remaining, callback=CallbackList(callbacks), reset_num_timesteps=resumed is None,
                    progress_bar=progress)
    env.close()
    model.save(final)
    seal(final, stamp, {"events": int(model.num_timesteps), "updates": int(getattr(model, "_n_updates", 0)),
                        "model_hash": model_hash(model)})
    return final


@dataclass(frozen=True)
class TrainRun:
    """One training run as an executor task (:func:`train_task`).

    Attributes:
        algo: ``ppo``, ``sac``, ``td3``, ``a2c`` or ``ddpg``.
        seed: Seed of the model and the training events.
        path: The run folder.
        events: Training events.
        env_id: The registered env trained on.
        checkpoint_every: Events between checkpoints.
        hyperparams: Entries over the YAML's (the zoo key ``n_envs`` included).
        force: Redo the run: neither its final model nor a checkpoint is reused.
        env_overrides: Env arguments on top of the id's.
    """

    algo: str
    seed: int
    path: str
    events: int
    env_id: str
    checkpoint_every: int
    hyperparams: dict[str, Any] = field(default_factory=dict)
    force: bool = False
    env_overrides: dict[str, Any] = field(default_factory=dict)


def train_task(task: TrainRun | tuple) -> str:
    """Run one :class:`TrainRun` (resuming it if interrupted); returns the run folder. (A
    tuple of its fields, in order, is taken too: what the tasks were before the dataclass.)"""
    if isinstance(task, tuple):
        task = TrainRun(*task)
    hp = dict(task.hyperparams)
    n_envs = hp.pop("n_envs", None)
    path = Path(task.path)
    if task.force:
        if (path / "final.zip").exists():
            (path / "final.zip").unlink()
        set_aside(path / "checkpoints")
    train(task.algo, task.env_id, task.events, seed=task.seed, out_dir=path, n_envs=n_envs, eval_freq=0,
          progress=False, hyperparams=hp, checkpoint_every=task.checkpoint_every, **task.env_overrides)
    return str(path)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="gfm-env train", description="Train a Stable-Baselines3 baseline on a "
                                     "DroopTuning env (one timestep = one event); rerunning resumes.")
    parser.add_argument("--algo", choices=sorted(ALGOS), default="ppo")
    parser.add_argument("--env", default=DEFAULT_ENV, choices=sorted(ENV_IDS))
    parser.add_argument("--timesteps", type=int, default=None, help="training events (default: the YAML's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=int, default=None)
    parser.add_argument("--eval-freq", type=int, default=2_000, help="events between evaluations/checkpoints")
    parser.add_argument("--out", type=Path, default=None, help="run folder (default results/rl/<algo>_<env>_s<seed>)")
    args = parser.parse_args(argv)
    from gfm_env.experiments.flags import check_out, locked, require_positive

    require_positive(parser, args, "timesteps", "n_envs")
    if args.eval_freq < 0:
        parser.error(f"--eval-freq must be an integer >= 0 (0: no evaluation), got {args.eval_freq}")
    if args.seed < 0:
        parser.error(f"--seed must be an integer >= 0, got {args.seed}")
    out = args.out or Path("results/rl") / f"{args.algo}_{args.env.split('/')[-1]}_s{args.seed}"
    check_out(parser, out)
    with locked(parser, out):
        path = train(args.algo, args.env, args.timesteps, args.seed, out, n_envs=args.n_envs,
                     eval_freq=args.eval_freq)
    print(f"model -> {path}")
