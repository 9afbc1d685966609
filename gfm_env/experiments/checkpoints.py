"""Checkpoints of an SB3 training run, and resuming one so that it is the uninterrupted run.

A checkpoint (:func:`save_checkpoint`, taken by :class:`StampedCheckpoint` at the start of
a rollout every ``every`` events) is three sealed files:

- the model (``<algo>_<events>_steps.zip``: weights, optimiser state, counters, the last
  observation);
- an off-policy algorithm's replay buffer (``<algo>_replay_buffer_<events>_steps.pkl``);
- the *resume state* (``<algo>_state_<events>_steps.pkl``, :func:`resume_state`): what the
  next events and updates depend on besides the model: every training lane's generator,
  event counter, topology and last action and cost, the monitor's running episodes, and the
  generators of torch, numpy and Python (actions are sampled, minibatches shuffled and
  replay batches drawn from them), and the action space's.

:func:`resume_point` loads the newest intact checkpoint with all three, so a run resumed
from it makes the same rollouts and updates as the run that was not interrupted and ends
with the same model, bit for bit (:func:`model_hash`; ``tests/test_training.py``). A
checkpoint without a resume state (written before there was one) cannot give that, so the
run starts afresh, saying so.
"""

from __future__ import annotations

import copy
import hashlib
import logging
import os
import pickle
import random
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecMonitor

from agents.sb3 import BatchedVecEnv
from gfm_env.provenance import read_sidecar, seal, status

logger = logging.getLogger(__name__)


class StampedCheckpoint(BaseCallback):
    """Save a checkpoint (:func:`save_checkpoint`) once every ``every`` events, sealed with
    the run's stamp, the events done and the monitor's length, so a resume can pick the
    newest *intact* checkpoint and cut the monitor back to it.

    A checkpoint is taken at the start of a rollout, when the model has made every update
    of the events it has seen (SB3 calls a callback's ``on_step`` inside a rollout, before
    that rollout's update) and the rollout buffer is empty. A resume from it therefore
    continues the same sequence of rollouts and updates.
    """

    def __init__(self, every: int, folder: Path, prefix: str, stamp: dict[str, Any], monitor: Path):
        super().__init__()
        self.every, self.folder, self.prefix, self.stamp, self.monitor = every, folder, prefix, stamp, monitor
        self.next_at: int | None = None

    def _on_rollout_start(self) -> None:
        done = int(self.model.num_timesteps)
        if self.next_at is None:  # a fresh run or a resume: the next multiple of the spacing
            self.next_at = (done // self.every + 1) * self.every
        if done >= self.next_at:
            save_checkpoint(self.model, self.folder, self.prefix, self.stamp, self.monitor)
            self.next_at = (done // self.every + 1) * self.every

    def _on_step(self) -> bool:
        return True


def save_checkpoint(model: BaseAlgorithm, folder: Path, prefix: str, stamp: dict[str, Any], monitor: Path) -> Path:
    """The model, its replay buffer (off-policy) and its resume state, each sealed; returns the model's path."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{prefix}_{model.num_timesteps}_steps.zip"
    model.save(path)
    extra: dict[str, Any] = {"events": int(model.num_timesteps), "updates": int(getattr(model, "_n_updates", 0)),
                             "monitor_lines": _count_lines(monitor)}
    if getattr(model, "replay_buffer", None) is not None:
        buffer = folder / f"{prefix}_replay_buffer_{model.num_timesteps}_steps.pkl"
        model.save_replay_buffer(buffer)
        seal(buffer, stamp)
        extra["replay_buffer"] = buffer.name
    if model.get_env() is not None:
        state = folder / f"{prefix}_state_{model.num_timesteps}_steps.pkl"
        tmp = state.with_name(state.name + ".tmp")
        tmp.write_bytes(pickle.dumps(resume_state(model)))
        os.replace(tmp, state)
        seal(state, stamp)
        extra["resume_state"] = state.name
    seal(path, stamp, extra)
    return path


#: What SB3's ``VecMonitor`` counts of the episodes under way.
_MONITOR = ("episode_returns", "episode_lengths", "episode_count", "t_start")


def _layers(model: BaseAlgorithm) -> tuple[VecMonitor | None, BatchedVecEnv]:
    env = model.get_env()
    monitor = env if isinstance(env, VecMonitor) else None
    batched = env.venv if monitor is not None else env
    if not isinstance(batched, BatchedVecEnv):
        raise TypeError(f"a resumable run trains on agents.sb3.BatchedVecEnv (in a VecMonitor or not), got "
                        f"{type(batched).__name__}")
    return monitor, batched


def resume_state(model: BaseAlgorithm) -> dict[str, Any]:
    """What a run's next events and updates depend on besides the model (module docstring).

    The model's env is :class:`agents.sb3.BatchedVecEnv`, in SB3's ``VecMonitor`` or not."""
    monitor, batched = _layers(model)
    return {"env": batched.venv.get_state(), "seeds": list(batched._seeds),
            "monitor": None if monitor is None else {k: copy.copy(getattr(monitor, k)) for k in _MONITOR},
            "torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate(),
            "action_space": model.action_space.np_random.bit_generator.state}


def restore_state(model: BaseAlgorithm, state: dict[str, Any]) -> None:
    """Put a :func:`resume_state` back: the lanes, the monitor and every generator."""
    monitor, batched = _layers(model)
    batched.venv.set_state(state["env"])
    batched._seeds = list(state["seeds"])
    if monitor is not None and state["monitor"] is not None:
        for key, value in state["monitor"].items():
            setattr(monitor, key, value)
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    model.action_space.np_random.bit_generator.state = state["action_space"]


def _count_lines(path: Path) -> int:
    if not path.exists():
        return 0
    with open(path, "rb") as f:
        return sum(1 for _ in f)


def checkpoints(folder: Path) -> list[tuple[int, Path]]:
    """``(events, path)`` of every checkpoint in ``folder``, oldest first."""
    found = []
    for p in folder.glob("*_steps.zip") if folder.exists() else []:
        m = re.search(r"_(\d+)_steps\.zip$", p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found)


def resume_point(algo: type[BaseAlgorithm], folder: Path, stamp: dict[str, Any], env: Any
                 ) -> tuple[BaseAlgorithm, dict[str, Any]] | None:
    """The newest checkpoint that is intact, made by this run and loads with its replay
    buffer and resume state, restored onto ``env`` and the generators; older ones are tried
    in turn when the newest is damaged. None: start afresh (only the untrained policy is
    left, or no checkpoint can be resumed bit for bit, which is logged)."""
    for events, path in reversed(checkpoints(folder)):
        if events == 0:  # the untrained policy: starting afresh is the same run (same seed, same init)
            return None
        if status(path, stamp) != "ok":
            logger.warning("checkpoint %s is %s; trying an older one", path, status(path, stamp))
            continue
        record = read_sidecar(path) or {}
        if not record.get("resume_state"):
            logger.warning("checkpoint %s has no resume state (it was written before runs saved one), so a resume "
                           "from it would not be the uninterrupted run; retraining from the start", path)
            return None
        try:
            state_path = folder / record["resume_state"]
            if status(state_path, stamp) != "ok":
                raise ValueError(f"resume state {state_path.name} is missing or damaged")
            state = pickle.loads(state_path.read_bytes())
            # force_reset=False keeps the saved last observation: the run goes on, it does not reset its lanes.
            model = algo.load(path, env=env, device="cpu", force_reset=False)
            if record.get("replay_buffer"):
                buffer = folder / record["replay_buffer"]
                if status(buffer, stamp) != "ok":
                    raise ValueError(f"replay buffer {buffer.name} is missing or truncated")
                model.load_replay_buffer(buffer)
            restore_state(model, state)
        except Exception as err:  # a checkpoint that does not load is skipped, whatever the cause
            logger.warning("checkpoint %s does not load (%s); trying an older one", path, err)
            continue
        return model, record
    return None


def model_hash(model: BaseAlgorithm) -> str:
    """A hash of what a model computes and learns from: every weight and optimiser state, bit
    for bit (unlike the zip's bytes, which hold the time it was written)."""
    h = hashlib.sha256()

    def feed(obj: Any) -> None:
        if isinstance(obj, torch.Tensor):
            h.update(obj.detach().cpu().contiguous().numpy().tobytes())
        elif isinstance(obj, dict):
            for k in sorted(obj, key=str):
                h.update(str(k).encode())
                feed(obj[k])
        elif isinstance(obj, (list, tuple)):
            for v in obj:
                feed(v)
        else:
            h.update(repr(obj).encode())

    feed(model.get_parameters())
    h.update(f"{model.num_timesteps},{getattr(model, '_n_updates', 0)}".encode())
    return h.hexdigest()[:16]


def set_aside(folder: Path, files: list[Path] | None = None) -> None:
    """Move what an earlier run left in ``folder`` (or just ``files``) to ``folder/stale/``
    when a run starts afresh (none of it could be resumed: other settings, truncated,
    unloadable, or a forced redo) or redoes its end, so it neither mixes with this run's
    checkpoints nor counts in its learning curve."""
    if not folder.exists():
        return
    files = [f for f in folder.iterdir() if f.is_file()] if files is None else [f for f in files if f.exists()]
    if files:
        (folder / "stale").mkdir(exist_ok=True)
        for f in files:
            os.replace(f, folder / "stale" / f.name)
        logger.warning("%d files of an earlier run moved to %s", len(files), folder / "stale")


def truncate_lines(path: Path, n: int) -> None:
    """Keep the first ``n`` lines of ``path`` (the monitor rows logged up to a checkpoint)."""
    if not path.exists():
        return
    with open(path, "rb") as f:
        lines = f.readlines()
    if len(lines) > n:
        path.write_bytes(b"".join(lines[:n]))


__all__ = ["StampedCheckpoint", "save_checkpoint", "resume_state", "restore_state", "checkpoints", "resume_point",
           "model_hash", "set_aside", "truncate_lines"]
