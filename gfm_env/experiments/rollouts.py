"""Rollouts: any set of tuners on the same seeded episodes, all in one batched vector env.

A *policy* is anything with SB3's ``predict``: a hand-written :class:`agents.base.Agent`,
an SB3 model, or a researcher's own class. :func:`run_policies` steps every policy on the
episode of every seed together (one batched simulation per topology per step); the events
depend on the seed alone, so every policy meets exactly the events of
:func:`gfm_env.env.event_plan`. A :class:`Trace` holds what each did.

SB3 models cross process boundaries as :class:`ModelRef` (algorithm and path) and are
loaded where the rollout runs (:func:`load_policy`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import Agent
from gfm_env import ENV_IDS
from gfm_env.env import DroopTuningVectorEnv


@dataclass
class Trace:
    """Per-event record of one policy: arrays (n_seeds, n_events)."""

    mp: np.ndarray
    J: np.ndarray
    stable: np.ndarray
    topology: np.ndarray


@dataclass(frozen=True)
class ModelRef:
    """An SB3 model on disk: its algorithm (``ppo``, ``sac``, ...; None: found by trying each) and zip."""

    algo: str | None
    path: str


def load_model(ref: ModelRef) -> Any:
    """The SB3 model ``ref`` points to, on the CPU.

    Raises:
        ValueError: The file is missing, or no algorithm loads it (the message names it).
    """
    from gfm_env.experiments.training import ALGOS

    path = Path(ref.path)
    if not path.is_file():
        raise ValueError(f"SB3 model {path} does not exist")
    algos = [ref.algo] if ref.algo else list(ALGOS)
    errors = []
    for algo in algos:
        if algo not in ALGOS:
            raise ValueError(f"SB3 model {path}: unknown algorithm {algo!r}; known: {sorted(ALGOS)}")
        try:
            return ALGOS[algo].load(path, device="cpu")
        except Exception as err:  # a zip of another algorithm, or not an SB3 zip at all
            errors.append(f"{algo}: {type(err).__name__}")
    raise ValueError(f"SB3 model {path} does not load as any of {algos} ({'; '.join(errors)})")


def load_policy(policy: Any) -> Any:
    """A policy ready to ``predict``: an SB3 model for a :class:`ModelRef`, else the policy itself."""
    return load_model(policy) if isinstance(policy, ModelRef) else policy


def act(policy: Any, obs: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """One batch of actions: a hand-written agent is told where episodes start; an SB3
    model (or any other ``predict``) acts deterministically."""
    if isinstance(policy, Agent):
        return policy.predict(obs, episode_start=starts)[0]
    return policy.predict(obs, deterministic=True)[0]


def env_kwargs(env_id: str, **overrides: Any) -> dict[str, Any]:
    """The arguments of the registered ``env_id`` with ``overrides`` on top.

    Raises:
        ValueError: ``env_id`` is not registered.
    """
    if env_id not in ENV_IDS:
        raise ValueError(f"env_id must be one of {sorted(ENV_IDS)}, got {env_id!r}")
    return {**ENV_IDS[env_id], **overrides}


def run_policies(policies: dict[str, Any], env_id: str, seeds: Sequence[int], n_events: int,
                 **overrides: Any) -> dict[str, Trace]:
    """Every policy on the episode of every seed of ``env_id`` (with ``overrides``), in one vector env.

    Sub-env ``p * len(seeds) + i`` runs policy p on seed ``seeds[i]``.
    """
    names = list(policies)
    loaded = {name: load_policy(policies[name]) for name in names}
    n = len(seeds)
    venv = DroopTuningVectorEnv(num_envs=n * len(names), **env_kwargs(env_id, **overrides, n_events=n_events))
    obs, _ = venv.reset(seed=[int(s) for _ in names for s in seeds])
    starts = np.ones(n, bool)
    rec = {k: np.zeros((len(names) * n, n_events)) for k in ("mp", "J", "stable")}
    topo = np.empty((len(names) * n, n_events), dtype=object)
    for t in range(n_events):
        actions = np.concatenate([np.asarray(act(loaded[name], obs[p * n:(p + 1) * n], starts), dtype=float)
                                  .reshape(n, -1) for p, name in enumerate(names)])
        obs, _, _, _, info = venv.step(actions)
        starts[:] = False
        for k in rec:
            rec[k][:, t] = info[k]
        topo[:, t] = info["topology"]
    return {name: Trace(mp=rec["mp"][p * n:(p + 1) * n], J=rec["J"][p * n:(p + 1) * n],
                        stable=rec["stable"][p * n:(p + 1) * n].astype(bool), topology=topo[p * n:(p + 1) * n])
            for p, name in enumerate(names)}


@dataclass(frozen=True)
class Rollout:
    """One executor task: ``policies`` on the episodes of ``seeds`` of ``env_id``.

    Attributes:
        policies: Name -> policy (an agent, or a :class:`ModelRef` loaded where the task runs).
        env_id: The registered env.
        seeds: One episode per seed.
        n_events: Events per episode.
        overrides: Env arguments on top of the id's.
    """

    policies: dict[str, Any]
    env_id: str
    seeds: tuple[int, ...]
    n_events: int
    overrides: dict[str, Any] = field(default_factory=dict)


def rollout_task(task: Rollout | tuple) -> dict[str, Trace]:
    """:func:`run_policies` of one :class:`Rollout` (or of a tuple of its fields, in order:
    what the tasks were before the dataclass)."""
    if isinstance(task, tuple):
        task = Rollout(*task)
    return run_policies(task.policies, task.env_id, task.seeds, task.n_events, **task.overrides)
