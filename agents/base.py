"""One protocol for every agent: Stable-Baselines3's ``predict``.

``predict(observation, state=None, episode_start=None, deterministic=False)`` takes a
batch of observations (n_envs, obs_dim) (or a single one) and returns ``(actions, state)``
with one action row per environment, so SB3's ``evaluate_policy`` and our benchmark score
hand-written tuners and SB3 policies with the same code. Hand-written agents keep their
memory per environment row and reset a row when ``episode_start`` says so; they read
only what the observation holds (:func:`unpack`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gfm_env.observation import Observation, ObservationLayout
from gfm_env.paper import MP_RANGE

__all__ = ["Agent", "Observation", "unpack"]


def unpack(obs: np.ndarray, n_actions: int = 1) -> Observation:
    """Split a batch of observations (n, obs_dim) into named fields (layout inferred from obs_dim)."""
    obs = np.atleast_2d(np.asarray(obs, dtype=float))
    return ObservationLayout.infer(obs.shape[1], n_actions).unpack(obs)


class Agent:
    """Base class: per-row memory, batch handling, the SB3 ``predict`` signature.

    Subclasses implement :meth:`reset_rows` and :meth:`act`.

    Args:
        mp_range: The env's gain range [pu] (actions map linearly onto it).
        n_actions: Action size of the env (1, or 35 for the MIMO env).
    """

    def __init__(self, mp_range: tuple[float, float] = MP_RANGE, n_actions: int = 1):
        lo, hi = mp_range
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"mp_range must be finite with 0 < low < high [pu], got {mp_range!r}")
        self.mp_range = (float(lo), float(hi))
        self.n_actions = n_actions
        self.n = 0

    # -- gain <-> action ---------------------------------------------------------------
    def to_action(self, mp: np.ndarray) -> np.ndarray:
        lo, hi = self.mp_range
        return 2.0 * (np.asarray(mp, float) - lo) / (hi - lo) - 1.0

    def to_mp(self, action: np.ndarray) -> np.ndarray:
        lo, hi = self.mp_range
        return lo + 0.5 * (np.asarray(action, float) + 1.0) * (hi - lo)

    # -- the protocol ------------------------------------------------------------------
    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = False) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=float)
        single = obs.ndim == 1
        batch = np.atleast_2d(obs)
        if batch.shape[0] != self.n:
            self.n = batch.shape[0]
            self.reset_rows(np.ones(self.n, dtype=bool))
        starts = np.zeros(self.n, bool) if episode_start is None else np.asarray(episode_start, bool).reshape(self.n)
        # An observation with progress 0 is the first of an episode whatever the caller says.
        starts = starts | (unpack(batch, self.n_actions).progress == 0.0)
        if starts.any():
            self.reset_rows(starts)
        actions = np.clip(self.act(unpack(batch, self.n_actions), starts), -1.0, 1.0).astype(np.float32)
        actions = actions.reshape(self.n, self.n_actions)
        return (actions[0] if single else actions), state

    def reset_rows(self, rows: np.ndarray) -> None:
        """Forget the memory of the environments where ``rows`` is True."""
        raise NotImplementedError

    def act(self, obs: Observation, starts: np.ndarray) -> np.ndarray:
        """Actions (n, n_actions) in [-1, 1] for this batch."""
        raise NotImplementedError
