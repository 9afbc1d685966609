"""One protocol for every agent: Stable-Baselines3's ``predict``.

``predict(observation, state=None, episode_start=None, deterministic=False)`` takes a
batch of observations (n_envs, obs_dim) (or a single one) and returns ``(actions, state)``
with one action row per environment, so SB3's ``evaluate_policy`` and our benchmark score
hand-written tuners and SB3 policies with the same code. Hand-written agents keep their
memory per environment row and reset a row when ``episode_start`` says so, or when the
observation is an episode's first (its J is 0: no event yet); they read only what the
observation holds (:func:`unpack`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gfm_env.observation import Observation, ObservationLayout
from gfm_env.paper import MP_RANGE

__all__ = ["Agent", "Observation", "unpack"]


def unpack(obs: np.ndarray, n_actions: int = 1, needs: tuple[str, ...] = (),
           layout: ObservationLayout | None = None) -> Observation:
    """Split a batch of observations (n, obs_dim) into named fields: by ``layout``, or by the
    layout inferred from obs_dim for a reader of the optional fields ``needs``
    (:meth:`~gfm_env.observation.ObservationLayout.infer`)."""
    obs = np.atleast_2d(np.asarray(obs, dtype=float))
    return (layout or ObservationLayout.infer(obs.shape[1], n_actions, needs)).unpack(obs)


class Agent:
    """Base class: per-row memory, batch handling, the SB3 ``predict`` signature.

    Subclasses implement :meth:`reset_rows` and :meth:`act`.

    Args:
        mp_range: The env's gain range [pu] (actions map linearly onto it).
        n_actions: Action size of the env (1, or 35 for the MIMO env).
        layout: The env's observation layout (:func:`gfm_env.env.layout_of`); None infers it
            from the observation's size for the fields the agent reads (:attr:`needs`).
    """

    #: Optional observation fields the agent reads (``"topology"``, ``"area"``).
    needs: tuple[str, ...] = ()

    def __init__(self, mp_range: tuple[float, float] = MP_RANGE, n_actions: int = 1,
                 layout: ObservationLayout | None = None):
        lo, hi = mp_range
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"mp_range must be finite with 0 < low < high [pu], got {mp_range!r}")
        self.mp_range = (float(lo), float(hi))
        self.n_actions = n_actions
        self.layout = layout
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
        fields = unpack(batch, self.n_actions, self.needs, self.layout)
        # An observation with J = 0 (no event yet) is the first of an episode whatever the caller says.
        starts = starts | (fields.J == 0.0)
        if starts.any():
            self.reset_rows(starts)
        actions = np.clip(self.act(fields, starts), -1.0, 1.0).astype(np.float32)
        actions = actions.reshape(self.n, self.n_actions)
        return (actions[0] if single else actions), state

    def reset_rows(self, rows: np.ndarray) -> None:
        """Forget the memory of the environments where ``rows`` is True."""
        raise NotImplementedError

    def act(self, obs: Observation, starts: np.ndarray) -> np.ndarray:
        """Actions (n, n_actions) in [-1, 1] for this batch."""
        raise NotImplementedError
