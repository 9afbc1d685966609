"""Hyperparameter search for the SB3 baselines; the best configuration is written back in the
rl-baselines3-zoo YAML layout.

Two schedulers over the same search space and the same trial (train a configuration,
score its deterministic policy on validation episodes):

- ``--scheduler sha`` (the benchmark's): synchronous successive halving on the project's
  executor (:mod:`gfm_env.experiments.hpsearch`, :func:`search_rl`), the budget every
  tuner of the benchmark gets, hand-written ones included; deterministic, so a search
  gives the same configuration on any executor;
- ``--scheduler asha`` (the default): Ray Tune's ASHA, described below.

Each trial trains one configuration on the env id for ``train_events`` events, in
``rungs`` equal slices; after every slice it scores the deterministic policy on
``val_lists`` validation episodes (seeds from :data:`VAL_SEED0`, unseen by training,
by SB3's evaluation and by the benchmark's lists) and reports their mean charged J
(``mean_cost``, lower is better). Trials search the keys of the algorithm's YAML entry
that :data:`SPACES` lists; every other key keeps its YAML value. All trials use the same
training seed and validation events (common random numbers: configurations differ, the
events do not).

Scheduler: ASHA (asynchronous successive halving, Li et al. 2020, "A System for Massively
Parallel Hyperparameter Tuning"): a trial reaching a rung continues only if its cost is in
the best 1/``reduction_factor`` of those that reached the rung, and no trial waits for
another, so a 2-CPU machine or a cluster stays busy. It suits this problem: a slice is
cheap compared with a whole run, and a bad learning rate shows after a slice or two.

Reproducibility: the sampled configurations follow ``seed`` (Tune's
``BasicVariantGenerator(random_state=seed)``), and each trial's training is seeded; which
trials ASHA stops can depend on the order in which trials reach a rung, so with more
than one concurrent trial the set of finished trials can differ between runs.

Writes under ``out``: ``<algo>.yml`` (the YAML entry of ``env_id`` with the best
configuration, ``n_timesteps`` kept at the YAML's), ``tune_<algo>.csv`` (every trial: its
configuration, rungs reached and costs), each with a provenance stamp, and Ray's own
trial folders under ``ray_results/``. Command line::

    gfm-env tune --algo ppo --trials 16 [--train-events 4000] [--rungs 4] [--ray-address HOST:PORT]
    python -m rl_zoo3.train --algo ppo --env gfm_env/DroopTuningRandom-v2 -conf results/tune/ppo.yml \\
        --gym-packages gfm_env        # the zoo reads the result unchanged
"""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gfm_env import executor as executors
from gfm_env.experiments.flags import check_out, locked, require_positive
from gfm_env.provenance import make_stamp, seal, up_to_date, write_text
from gfm_env.results import write_csv

logger = logging.getLogger(__name__)

#: The schedulers of ``--scheduler``.
SCHEDULERS = ("asha", "sha")
#: Seeds of the validation episodes (training uses 0.., SB3's evaluation 10,000.., the
#: benchmark's lists 1000..).
VAL_SEED0 = 20_000
#: Search space per algorithm: key -> ("loguniform", low, high) or ("choice", [values]).
#: Only keys present in the algorithm's YAML entry are searched.
_OFF_POLICY = {
    "learning_rate": ("loguniform", 1e-4, 1e-2),
    "batch_size": ("choice", [64, 128, 256]),
    "gamma": ("choice", [0.0, 0.5, 0.9, 0.99]),
    "tau": ("choice", [0.005, 0.02, 0.05]),
    "gradient_steps": ("choice", [1, 2, 4, 8]),
    "noise_std": ("choice", [0.05, 0.1, 0.2]),
    "policy_kwargs": ("choice", ["dict(net_arch=[64, 64])", "dict(net_arch=[256, 256])"]),
}
SPACES: dict[str, dict[str, tuple]] = {
    "ppo": {
        "learning_rate": ("loguniform", 1e-5, 1e-2),
        "n_steps": ("choice", [15, 30, 60]),
        "batch_size": ("choice", [60, 120, 240]),
        "n_epochs": ("choice", [5, 10, 20]),
        "gamma": ("choice", [0.0, 0.5, 0.9, 0.99]),
        "gae_lambda": ("choice", [0.8, 0.9, 0.95, 1.0]),
        "ent_coef": ("choice", [0.0, 1e-4, 1e-3, 1e-2]),
        "policy_kwargs": ("choice", ["dict(net_arch=[64, 64])", "dict(net_arch=[256, 256])"]),
    },
    "a2c": {
        "learning_rate": ("loguniform", 1e-5, 1e-2),
        "n_steps": ("choice", [4, 8, 16]),
        "gamma": ("choice", [0.0, 0.5, 0.9, 0.99]),
        "gae_lambda": ("choice", [0.8, 0.9, 0.95, 1.0]),
        "ent_coef": ("choice", [0.0, 1e-4, 1e-3, 1e-2]),
        "policy_kwargs": ("choice", ["dict(net_arch=[64, 64])", "dict(net_arch=[256, 256])"]),
    },
    "sac": dict(_OFF_POLICY),
    "td3": dict(_OFF_POLICY),
    "ddpg": dict(_OFF_POLICY),
}


def search_space(algo: str, entry: dict[str, Any]) -> dict[str, tuple]:
    """The part of :data:`SPACES` that applies to a YAML entry (its keys only).

    Raises:
        ValueError: Unknown ``algo``.
    """
    if algo not in SPACES:
        raise ValueError(f"algo must be one of {sorted(SPACES)}, got {algo!r}")
    return {k: v for k, v in SPACES[algo].items() if k in entry}


def _tune_space(space: dict[str, tuple]) -> dict[str, Any]:
    from ray import tune

    out = {}
    for key, (kind, *args) in space.items():
        out[key] = tune.loguniform(*args) if kind == "loguniform" else tune.choice(args[0])
    return out


def validation_cost(model: Any, env_id: str, lists: int, n_events: int, first: int = VAL_SEED0,
                    **overrides: Any) -> float:
    """Mean charged J of ``model``'s deterministic policy on ``lists`` validation episodes of
    ``env_id`` (seeded from ``first``)."""
    from gfm_env.experiments.rollouts import run_policies

    trace = run_policies({"m": model}, env_id, list(range(first, first + lists)), n_events, **overrides)["m"]
    return float(np.mean(trace.J))


def rl_round_task(task: tuple) -> float:
    """One successive-halving round of an SB3 configuration: train it on from where the last
    round stopped, then score it on the validation episodes. The model, its replay buffer
    and its resume state (the lanes and the generators,
    :func:`gfm_env.experiments.checkpoints.resume_state`) are kept on disk between rounds, so
    the rounds together train exactly as one uninterrupted run would.

    ``task``: ((trial, configuration, events before, events after, replicate), algo, env id,
    fixed hyperparameters, trial folder, seed, validation lists, validation events[, first
    validation seed]); replicate r trains with seed ``seed + r``.
    """
    import pickle

    from agents.sb3 import BatchedVecEnv
    from gfm_env.experiments.checkpoints import restore_state, resume_state
    from gfm_env.experiments.rollouts import env_kwargs
    from gfm_env.experiments.training import ALGOS, _model, load_hyperparams

    (trial, config, before, after, replicate), algo, env_id, fixed, folder, seed, val_lists, val_events, *first = task
    seed += replicate
    hp = {**load_hyperparams(algo, env_id), **fixed, **config}
    env = BatchedVecEnv(int(hp.get("n_envs", 8)), **env_kwargs(env_id))
    path = Path(folder) / f"trial_{trial}_s{seed}.zip"
    state, buffer = path.with_suffix(".state.pkl"), path.with_suffix(".buffer.pkl")
    if before == 0:
        env.seed(seed)
        model = _model(algo, env, hp, seed)
    else:
        model = ALGOS[algo].load(path, env=env, device="cpu", force_reset=False)
        if buffer.exists():
            model.load_replay_buffer(buffer)
        restore_state(model, pickle.loads(state.read_bytes()))
    model.learn(max(1, after - model.num_timesteps), reset_num_timesteps=before == 0)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    state.write_bytes(pickle.dumps(resume_state(model)))
    if getattr(model, "replay_buffer", None) is not None:
        model.save_replay_buffer(buffer)
    env.close()
    return validation_cost(model, env_id, val_lists, val_events, *first)


def search_rl(algo: str, env_id: str, budget: Any, folder: Path, executor: Any = None, val_lists: int = 4,
              val_events: int = 30, fixed: dict[str, Any] | None = None) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Synchronous successive halving of ``algo``'s configurations (:data:`SPACES`) on ``env_id``.

    Args:
        budget: A :class:`gfm_env.experiments.hpsearch.SearchBudget`.
        folder: Where the trials' models live between rounds.
        executor: Runs each round's trials (one task each).
        fixed: Hyperparameters set for every trial and not searched.

    Returns:
        The best configuration (its searched keys) and one row per trial and round.
    """
    from gfm_env.experiments.hpsearch import sample_configs, successive_halving
    from gfm_env.experiments.training import load_hyperparams

    entry = {**load_hyperparams(algo, env_id), **(fixed or {})}
    space = {k: v for k, v in search_space(algo, entry).items() if k not in (fixed or {})}
    configs = [{k: _plain(v) for k, v in c.items()} for c in sample_configs(space, budget.trials, budget.seed)]
    best, rows = successive_halving(
        configs, budget, rl_round_task, executor,
        wrap=lambda a: (a, algo, env_id, dict(fixed or {}), str(folder), budget.seed, val_lists, val_events))
    return configs[best], rows


def trial(config: dict[str, Any], *, algo: str, env_id: str, fixed: dict[str, Any], train_events: int, rungs: int,
          seed: int, val_lists: int, val_events: int) -> None:
    """One Tune trial: train ``config`` in ``rungs`` slices, reporting the validation cost after each."""
    from ray import tune

    from agents.sb3 import BatchedVecEnv
    from gfm_env.executor import worker_init
    from gfm_env.experiments.training import _model, env_kwargs_of, load_hyperparams

    worker_init()
    hp = {**load_hyperparams(algo, env_id), **fixed, **config}
    kwargs = env_kwargs_of(env_id)
    env = BatchedVecEnv(int(hp.get("n_envs", 8)), **kwargs)
    env.seed(seed)
    model = _model(algo, env, hp, seed)
    step = math.ceil(train_events / rungs)
    for rung in range(1, rungs + 1):
        model.learn(min(step, train_events - model.num_timesteps), reset_num_timesteps=rung == 1)
        tune.report({"mean_cost": validation_cost(model, env_id, val_lists, val_events),
                     "events": int(model.num_timesteps), "rung": rung})
    env.close()


def run_tune(algo: str, trials: int, out: Path, env_id: str = "gfm_env/DroopTuningRandom-v3",
             train_events: int = 4_000, rungs: int = 4, seed: int = 0, val_lists: int = 4, val_events: int = 30,
             reduction_factor: int = 2, address: str | None = None, num_cpus: int | None = None,
             fixed: dict[str, Any] | None = None, force: bool = False, scheduler: str = "asha",
             jobs: int = 1) -> Path:
    """Search ``trials`` configurations of ``algo`` with ASHA (or ``scheduler="sha"``:
    synchronous successive halving on ``jobs`` local processes, or on the Ray cluster at
    ``address``); returns the written ``<algo>.yml``.

    ``fixed`` replaces YAML entries for every trial without searching them (a tiny run's
    ``n_envs``, say); they are written to the YAML with the best configuration. A search
    whose files are intact and stamped with the same settings is not redone (``force``
    redoes it).

    Raises:
        ValueError: A count out of range (named), an unknown algorithm or env id, or an
            unreachable ``address``.
    """
    for name, value, low in (("trials", trials, 1), ("train_events", train_events, 1), ("rungs", rungs, 1),
                             ("val_lists", val_lists, 1), ("val_events", val_events, 1),
                             ("reduction_factor", reduction_factor, 2)):
        if isinstance(value, bool) or not (isinstance(value, int) and value >= low):
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    from gfm_env.experiments.training import load_hyperparams

    entry = {**load_hyperparams(algo, env_id), **(fixed or {})}
    space = {k: v for k, v in search_space(algo, entry).items() if k not in (fixed or {})}
    if scheduler not in SCHEDULERS:
        raise ValueError(f"scheduler must be one of {SCHEDULERS}, got {scheduler!r}")
    budget = {"trials": trials, "train_events": train_events, "rungs": rungs, "seed": seed, "val_lists": val_lists,
              "val_events": val_events, "reduction_factor": reduction_factor}
    stamp = make_stamp("tune", code=(run_tune,), algo=algo, env_id=env_id, budget=budget, space=space,
                       yaml_entry=entry, **({"scheduler": scheduler} if scheduler != "asha" else {}))
    out = Path(out).resolve()
    path, table = out / f"{algo}.yml", out / f"tune_{algo}.csv"
    if not force and up_to_date(path, stamp, "the search") and up_to_date(table, stamp, "the trials"):
        logger.info("tune %s: results present, not redone (--force redoes)", algo)
        return path
    out.mkdir(parents=True, exist_ok=True)
    if scheduler == "sha":
        from gfm_env.experiments.hpsearch import SearchBudget

        search = SearchBudget(trials, train_events, rungs, reduction_factor, seed)
        executor = executors.make_executor("ray" if address else "local", jobs=jobs, address=address,
                                           num_cpus=num_cpus)
        with executor:
            best_config, rows = search_rl(algo, env_id, search, out / "trials" / algo, executor, val_lists,
                                          val_events, fixed)
        final = [r for r in rows if r["rung"] == rungs]
        best = min(final, key=lambda r: (r["score"], r["trial"]))
        write_csv(table, rows)
        seal(table, stamp)
        header = (f"# rl-baselines3-zoo layout, written by gfm-env tune --scheduler sha: best of {trials} trials of "
                  f"{algo} on {env_id}\n# (successive halving: {rungs} rounds to {train_events} events, keeping "
                  f"1/{reduction_factor}; validation cost {best['score']:.4g} on {val_lists} x {val_events} events). "
                  f"Trials: {table.name}.\n")
        write_text(path, header + yaml.safe_dump({env_id: {**entry, **best_config}}, sort_keys=False), stamp)
        logger.info("tune %s (sha): best trial %d (cost %.4g) -> %s", algo, best["trial"], best["score"], path)
        return path

    from ray import tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.basic_variant import BasicVariantGenerator

    with executors.RayExecutor(address, num_cpus=num_cpus) as ray_exec:
        trainable = tune.with_resources(
            tune.with_parameters(trial, algo=algo, env_id=env_id, fixed=fixed or {}, train_events=train_events,
                                 rungs=rungs, seed=seed, val_lists=val_lists, val_events=val_events), {"cpu": 1})
        tuner = tune.Tuner(
            trainable, param_space=_tune_space(space),
            tune_config=tune.TuneConfig(
                metric="mean_cost", mode="min", num_samples=trials,
                scheduler=ASHAScheduler(time_attr="training_iteration", max_t=rungs, grace_period=1,
                                        reduction_factor=reduction_factor),
                search_alg=BasicVariantGenerator(random_state=seed, max_concurrent=ray_exec.workers)),
            run_config=tune.RunConfig(name=algo, storage_path=str(out / "ray_results"), verbose=0))
        grid = tuner.fit()
    rows = []
    for k, result in enumerate(grid):
        if result.error is not None:
            raise RuntimeError(f"tune trial {k} of {algo} failed: {result.error}")
        rows.append({"trial": k, **{f"config/{key}": result.config[key] for key in space},
                     "rungs": int(result.metrics["training_iteration"]), "events": int(result.metrics["events"]),
                     "mean_cost": float(result.metrics["mean_cost"])})
    top = max(r["rungs"] for r in rows)
    best = min((r for r in rows if r["rungs"] == top), key=lambda r: (r["mean_cost"], r["trial"]))
    best_config = {key: _plain(best[f"config/{key}"]) for key in space}
    write_csv(table, sorted(rows, key=lambda r: r["trial"]))
    seal(table, stamp)
    header = (f"# rl-baselines3-zoo layout, written by gfm-env tune: best of {trials} ASHA trials of {algo} on "
              f"{env_id}\n# ({train_events} events in {rungs} rungs each; validation cost {best['mean_cost']:.4g} "
              f"on {val_lists} x {val_events} events). Trials: {table.name}.\n")
    write_text(path, header + yaml.safe_dump({env_id: {**entry, **best_config}}, sort_keys=False), stamp)
    logger.info("tune %s: best trial %d (cost %.4g) -> %s", algo, best["trial"], best["mean_cost"], path)
    return path


def _plain(value: Any) -> Any:
    """numpy scalars as Python numbers, for YAML."""
    return value.item() if isinstance(value, np.generic) else value


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="gfm-env tune", description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="ppo", choices=sorted(SPACES))
    parser.add_argument("--env", default="gfm_env/DroopTuningRandom-v3", help="registered env id")
    parser.add_argument("--scheduler", default="asha", choices=SCHEDULERS,
                        help="asha (Ray Tune) or sha (synchronous successive halving, the benchmark's)")
    parser.add_argument("--jobs", type=int, default=1, help="local processes of --scheduler sha without "
                        "--ray-address")
    parser.add_argument("--trials", type=int, default=16, help="configurations sampled")
    parser.add_argument("--train-events", type=int, default=4_000, help="events of a trial that runs to the end")
    parser.add_argument("--rungs", type=int, default=4, help="slices of a trial (ASHA's rungs)")
    parser.add_argument("--reduction-factor", type=int, default=2, help="ASHA keeps the best 1/this at each rung")
    parser.add_argument("--val-lists", type=int, default=4, help="validation episodes")
    parser.add_argument("--val-events", type=int, default=30, help="events per validation episode")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--ray-address", help="running Ray cluster; default: a local Ray on this machine")
    parser.add_argument("--num-cpus", type=int, help="CPUs of the local Ray (default: all)")
    parser.add_argument("--out", type=Path, default=Path("results/tune"))
    parser.add_argument("--force", action="store_true", help="redo a search whose results are present")
    args = parser.parse_args(argv)
    require_positive(parser, args, "trials", "train_events", "rungs", "val_lists", "val_events", "num_cpus", "jobs")
    if args.reduction_factor < 2:
        parser.error(f"--reduction-factor must be an integer >= 2, got {args.reduction_factor}")
    from gfm_env import ENV_IDS

    if args.env not in ENV_IDS:
        parser.error(f"--env must be one of {sorted(ENV_IDS)}, got {args.env!r}")
    if args.ray_address is not None:
        try:
            executors.check_address(args.ray_address)
        except ValueError as err:
            parser.error(f"--ray-address: {err}")
    if args.seed < 0:
        parser.error(f"--seed must be an integer >= 0, got {args.seed}")
    check_out(parser, args.out)
    with locked(parser, args.out):
        try:
            path = run_tune(args.algo, args.trials, args.out, args.env, args.train_events, args.rungs, args.seed,
                            args.val_lists, args.val_events, args.reduction_factor, args.ray_address, args.num_cpus,
                            force=args.force, scheduler=args.scheduler, jobs=args.jobs)
        except executors.ClusterUnreachable as err:
            parser.error(f"--ray-address: {err}")
    print(f"best configuration -> {path}")
