"""Reference agents: a fixed gain, and an oracle that knows the optimum per topology."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.base import Agent, Observation
from gfm_env.observation import TOPOLOGY_NAMES
from gfm_env.paper import MP_RANGE
from gfm_env.results import read_frame


def optima_from_sweep(csv_path: Path, mp_range: tuple[float, float] = MP_RANGE) -> dict[str, float]:
    """Cost-optimal stable gain per topology in a sweep CSV, gains within ``mp_range`` [pu]."""
    rows = read_frame(csv_path)
    lo, hi = mp_range
    usable = rows[(rows["mp"] >= lo) & (rows["mp"] <= hi) & rows["stable"]]
    optima = {}
    for t in dict.fromkeys(rows["scenario"]):
        on = usable[usable["scenario"] == t]
        optima[t] = min(zip(on["J"], on["mp"]))[1]  # the lowest J, then the lowest gain
    return optima


class FixedGain(Agent):
    """Always the same gain ``mp`` [pu] (e.g. the paper's heuristic 0.0235, clipped to the range)."""

    def __init__(self, mp: float, **kwargs):
        super().__init__(**kwargs)
        if not (np.isfinite(mp) and mp > 0):
            raise ValueError(f"mp must be finite and > 0 pu, got {mp!r}")
        self.mp = float(mp)

    def reset_rows(self, rows: np.ndarray) -> None:
        pass

    def act(self, obs: Observation, starts: np.ndarray) -> np.ndarray:
        return np.full((self.n, self.n_actions), self.to_action(self.mp))


class Oracle(Agent):
    """The best gain of each topology, read off a cached sweep (the regret reference).

    It needs the topology, so it only runs on envs built with ``observe_topology=True``.

    Args:
        best: Optimal gain per topology name [pu], for every topology of the grid (its
            ``layout``'s; without one, the 68-bus's S1-S4).
    """

    needs = ("topology",)

    def __init__(self, best: dict[str, float], **kwargs):
        super().__init__(**kwargs)
        names = self.layout.topologies if self.layout is not None else TOPOLOGY_NAMES
        missing = [t for t in names if t not in best]
        if missing:
            raise ValueError(f"best must give a gain for every topology, missing {missing}")
        self.best = np.array([best[t] for t in names])

    @classmethod
    def from_sweep(cls, csv_path: Path, **kwargs) -> Oracle:
        """The oracle of a ``scripts/sweep.py`` CSV (see :func:`optima_from_sweep`)."""
        return cls(optima_from_sweep(csv_path, kwargs.get("mp_range", MP_RANGE)), **kwargs)

    def reset_rows(self, rows: np.ndarray) -> None:
        pass

    def act(self, obs: Observation, starts: np.ndarray) -> np.ndarray:
        if obs.topology is None:
            raise ValueError("Oracle needs the topology in the observation: make the env with observe_topology=True")
        return np.repeat(self.to_action(self.best[obs.topology])[:, None], self.n_actions, axis=1)
