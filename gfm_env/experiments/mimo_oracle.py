"""Per-event oracle for a multi-dimensional action (zonal, P+Q, per-GFM), by batched coordinate search.

The scalar oracle (:mod:`gfm_env.experiments.oracle`) gives each event's best common gain; this one
gives its best action vector, for an env whose action has ``n`` channels, searching the
box [-1, 1]^n of action units (the env maps each channel onto its gain range).

Method: cyclic coordinate search, batched across events. It starts from each event's
best *common* gain (every gain channel at the scalar optimum, a Q-V droop channel at the
model's ``mq``), so the result is never worse than the best common gain (for the zonal and
per-GFM modes the start is the common env's optimum, bit for bit where its gain survives
the gain -> action -> gain round trip exactly; the env's action-to-gain map cannot reach
every gain, so elsewhere it is 1 ulp off and J within ~1e-16). Each pass visits every
channel in turn: a grid of ``grid`` values along it (others held), then
``golden_rounds`` of golden-section search on the bracket around the best grid value;
the channel keeps the best value seen, the current one included, so J never rises.
Simulation goes through the scalar oracle's evaluator
(:func:`gfm_env.experiments.oracle.simulate_missing`) and the search through its
:func:`~gfm_env.experiments.oracle.golden_section`, with ``reuse=False``: each round
simulates both interior points of the bracket, where the scalar oracle reuses one, since
reusing would move every vector optimum the spatial study has recorded.

Why coordinate search: every event of a batch evaluates the same kind of candidate at the
same time, so each grid or golden step is one batched simulation of all events (the
engine's strength); bounds are trivial; and the result is deterministic. Nelder-Mead
runs sequentially per event (n + 1 simplex points, one move at a time), and CMA-ES needs
random populations of ~4 + 3 ln n per generation and many generations; both parallelise
across events less cleanly. What coordinate search can miss: optima reached only by
moving several channels together (strong interactions); the result is an upper bound on
the true per-event optimum, tighter with more passes (the number is recorded).

Cache: ``<cache_dir>/mimo_oracle_<hash>.json`` (:func:`gfm_env.keys.cache_key`: the model,
cost, window, penalty, the action kind by name with its ranges, the search settings and the
code that computes J), evaluations keyed by event hash
and action vector, the optima by event hash and start, every entry sealed
(:class:`gfm_env.experiments.oracle.SealedCache`: an edited one is named, set aside and recomputed);
a cache that does not parse is set aside and rebuilt.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gfm_env.actions import action_kind
from gfm_env.config import EnvConfig
from gfm_env.env import PlannedEvent
from gfm_env.evaluate import charged_cost, score
from gfm_env.executor import Executor
from gfm_env.experiments.oracle import MAX_BATCH, SealedCache, event_hash, golden_section, simulate_missing
from gfm_env.keys import cache_key, setting, simulated
from gfm_env.simulator import get_system


@dataclass(frozen=True)
class VectorOptimum:
    """The best action found for an event (action units), its gains and its cost."""

    action: tuple[float, ...]
    J: float


def action_chunk(task: tuple[EnvConfig, str, list, np.ndarray, list]) -> np.ndarray:
    """J the env charges for one batch ``(cfg, topology, disturbances, actions (B, n), refs)``."""
    cfg, topology, disturbances, actions, refs = task
    settings = action_kind(cfg).settings(actions)
    extra = {"gfm": settings.overrides} if settings.overrides else {}
    sc = score(get_system(topology, cfg.model, cfg.grid), disturbances, settings.mp, spec=cfg.cost, t_end=cfg.t_end,
               refs=refs,
               **extra)
    return charged_cost(sc, cfg.cost.weights, cfg.penalty, cfg.unstable_penalty)


class VectorCostTable:
    """J(event, action vector) for one multi-channel env configuration, memoised and persisted.

    Args:
        cfg: The env configuration (its ``n_actions`` channels).
        cache_dir: Folder of the on-disk cache (None: in memory only).
        executor: Runs the simulation chunks (default: here); J does not depend on it.
        grid: Grid values per channel and pass (ends included).
        golden_rounds: Golden-section rounds per channel and pass.
        passes: Passes over all channels.
    """

    def __init__(self, cfg: EnvConfig, cache_dir: Path | None = None, executor: Executor | None = None,
                 grid: int = 9, golden_rounds: int = 6, passes: int = 2, batch: int = MAX_BATCH):
        for name, value, low in (("grid", grid, 3), ("golden_rounds", golden_rounds, 0), ("passes", passes, 1),
                                 ("batch", batch, 1)):
            if isinstance(value, bool) or not (isinstance(value, int) and value >= low):
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        self.cfg, self.executor, self.batch = cfg, executor, batch
        self.grid, self.golden_rounds, self.passes = grid, golden_rounds, passes
        self.n = cfg.n_actions
        self.key = cache_key("mimo-oracle-v3", simulated=simulated(cfg), setting=setting(cfg), code=(action_chunk,),
                             grid=grid, golden_rounds=golden_rounds, passes=passes)
        self.path = None if cache_dir is None else Path(cache_dir) / f"mimo_oracle_{self.key}.json"
        self._store = SealedCache(self.path, self.key)
        self.evals: dict[str, float] = {}
        self.optima: dict[str, VectorOptimum] = {}
        self.n_simulated = 0
        self._load()

    # -- persistence ---------------------------------------------------------------------
    def _load(self) -> None:
        def decode(data: dict[str, dict]) -> tuple[dict, dict]:
            return ({k: float(v) for k, v in data.get("evals", {}).items()},
                    {k: VectorOptimum(tuple(float(x) for x in a), float(j))
                     for k, (a, j) in data.get("optima", {}).items()})

        self.evals, self.optima = self._store.load_as(decode)

    def save(self) -> None:
        self._store.save({"evals": self.evals, "optima": {k: [list(o.action), o.J] for k, o in self.optima.items()}})

    # -- evaluation ----------------------------------------------------------------------
    @staticmethod
    def _key(event_key: str, action: np.ndarray) -> str:
        return event_key + "|" + ",".join(repr(float(v)) for v in action)

    def cost(self, events: Sequence[PlannedEvent], actions: np.ndarray) -> np.ndarray:
        """J of each (event, action row), simulating only pairs not seen before (batched per topology)."""
        actions = np.asarray(actions, dtype=float).reshape(len(events), self.n)
        if np.any(np.abs(actions) > 1):
            raise ValueError("actions must lie in [-1, 1] (action units)")
        keys = [self._key(event_hash(ev), a) for ev, a in zip(events, actions)]
        todo: dict[str, tuple[PlannedEvent, np.ndarray]] = {}
        for k, ev, a in zip(keys, events, actions):
            if k not in self.evals:
                todo.setdefault(k, (ev, a))
        self.evals.update(simulate_missing(self.cfg, todo, action_chunk, self.executor, self.batch))
        self.n_simulated += len(todo)
        return np.array([self.evals[k] for k in keys])

    def optimum(self, events: Sequence[PlannedEvent], start: np.ndarray) -> list[VectorOptimum]:
        """Each event's best action by coordinate search from ``start`` (n_events, n) (cached)."""
        start = np.asarray(start, dtype=float).reshape(len(events), self.n)
        keys = [self._key(event_hash(ev), s) for ev, s in zip(events, start)]
        new = [i for i, k in enumerate(keys) if k not in self.optima]
        # One search per distinct (event, start).
        first: dict[str, int] = {}
        for i in new:
            first.setdefault(keys[i], i)
        idx = list(first.values())
        if idx:
            x, J = self._search([events[i] for i in idx], start[idx])
            for i, xi, ji in zip(idx, x, J):
                self.optima[keys[i]] = VectorOptimum(tuple(float(v) for v in xi), float(ji))
            self.save()
        return [self.optima[k] for k in keys]

    def _search(self, events: list[PlannedEvent], start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = start.copy()
        J = self.cost(events, x)
        m = len(events)
        g = np.linspace(-1.0, 1.0, self.grid)
        for _ in range(self.passes):
            for c in range(self.n):
                cand = np.repeat(x[:, None, :], self.grid, axis=1)
                cand[:, :, c] = g[None, :]
                Jg = self.cost([ev for ev in events for _ in g], cand.reshape(-1, self.n)).reshape(m, self.grid)
                best = np.argmin(Jg, axis=1)
                better = Jg[np.arange(m), best] < J
                x[better, c] = g[best[better]]
                J = np.where(better, Jg[np.arange(m), best], J)
                # Golden section on the bracket around the best grid value, keeping the best point seen.
                def pair(points: np.ndarray, c: int = c) -> np.ndarray:
                    nonlocal x, J
                    trial = np.repeat(x, 2, axis=0).reshape(m, 2, self.n).transpose(1, 0, 2).copy()
                    trial[:, :, c] = points
                    Jt = self.cost(events * 2, trial.reshape(-1, self.n)).reshape(2, m)
                    k = np.argmin(Jt, axis=0)
                    jt = Jt[k, np.arange(m)]
                    pt = np.where(k == 0, points[0], points[1])
                    better = jt < J
                    x[better, c] = pt[better]
                    J = np.where(better, jt, J)
                    return Jt

                golden_section(g[np.maximum(best - 1, 0)], g[np.minimum(best + 1, self.grid - 1)], pair,
                               self.golden_rounds, reuse=False)
        return x, J
