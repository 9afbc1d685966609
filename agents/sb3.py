"""Stable-Baselines3 glue: our batched vector env as an SB3 VecEnv."""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from gfm_env.env import DroopTuningVectorEnv


class BatchedVecEnv(VecEnv):
    """SB3 ``VecEnv`` over :class:`DroopTuningVectorEnv`: one batched simulation per step.

    SB3 resets a finished environment in the same step and passes its last observation
    as ``info["terminal_observation"]``; this adapter does that on top of the vector
    env's next-step autoreset. Seeding is SB3's: :meth:`seed` sets the seeds the next
    :meth:`reset` uses, once; every later reset continues each environment's generator,
    as ``DummyVecEnv`` over single envs does (so an ``EvalCallback`` seeded once gives the
    same evaluations on a rerun). ``get_attr``, ``set_attr`` and ``env_method`` answer per
    environment (:data:`gfm_env.env.LANE_ATTRIBUTES`).
    """

    def __init__(self, num_envs: int, **env_kwargs: Any):
        self.venv = DroopTuningVectorEnv(num_envs=num_envs, **env_kwargs)
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, infos = self.venv.reset(seed=seeds)
        self.reset_infos = [{k: v[i] for k, v in infos.items() if not k.startswith("_")} for i in range(self.num_envs)]
        self._reset_seeds()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        dones = terminated | truncated
        per_env = [{k: v[i] for k, v in infos.items() if not k.startswith("_") and infos.get(f"_{k}", [True])[i]}
                   for i in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            per_env[i]["terminal_observation"] = obs[i]
            per_env[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        if dones.any():
            obs = self.venv.reset_done()
        return obs, rewards.astype(np.float32), dones, per_env

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        values = self.venv.get_attr(attr_name)
        return [values[i] for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        current = list(self.venv.get_attr(attr_name))
        for i in self._indices(indices):
            current[i] = value
        self.venv.set_attr(attr_name, current)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        values = self.venv.call(method_name, *args, **kwargs)
        return [values[i] for i in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)
