"""Per-event oracle: each event's own cost-optimal droop gain, by batched simulation, cached on disk.

The benchmark's regret is measured against the best any gain in the range could do on
*the same event*. Events come from :func:`gfm_env.env.event_plan`, so the oracle sees
exactly what the env charges (same references, same :func:`~gfm_env.evaluate.charged_cost`).

Search, per event (all events of a topology batched into one simulation per round):

1. a grid of :data:`GRID_POINTS` (21) gains spanning the range, ends included;
2. golden-section refinement on the bracket around the best grid point
   (:data:`GOLDEN_ITERATIONS` = 14 rounds shrink the 1.9e-3-pu bracket to 2e-6 pu).

J* is the lowest cost seen, and the gain that gave it. The cost is flat near its minimum
and can have a second, shallower minimum (S4); the grid makes the search global at its
spacing, 0.00095 pu. Every evaluation is kept (``evals``), so the static oracle (the
best *fixed* gain over a whole episode, :meth:`CostTable.best_fixed_gains`) reuses them.

Cache: ``<cache_dir>/oracle_<scoring hash>.json``, keyed inside by a hash of each event's
content (topology, disturbance, references) under a hash of everything else that sets
J (:func:`gfm_env.keys.cache_key`: model, cost, window, penalty rule, the action kind, the
search's sizes and the code that computes J); optima are kept per search range (the config's
``mp_range``). Every entry is sealed (:class:`SealedCache`): an edited or damaged one is
named, set aside and computed again; a file that does not parse is set aside (renamed
``.corrupt``) and rebuilt, with a warning naming it.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Callable, Hashable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from gfm_env.config import EnvConfig
from gfm_env.env import PlannedEvent
from gfm_env.evaluate import charged_cost, score
from gfm_env.executor import Executor, mapper
from gfm_env.keys import cache_key, setting, simulated
from gfm_env.provenance import content_hash
from gfm_env.simulator import get_system

logger = logging.getLogger(__name__)

GRID_POINTS = 21
GOLDEN_ITERATIONS = 14
#: Rows per batched simulation (one task of the executor).
MAX_BATCH = 256
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0
T = TypeVar("T")


def scoring_hash(cfg: EnvConfig) -> str:
    """The cache's key (:func:`gfm_env.keys.cache_key`): what sets an event's J besides the
    event (model, cost, window, penalty), the action kind (one common gain: each entry is
    keyed by its gain) and the code of :func:`charged_chunk`, which computes every J."""
    if cfg.action != "common" or cfg.tune_mq:
        raise ValueError("the scalar oracle needs a common gain and no mq action (action='common', tune_mq off); "
                         "gfm_env.experiments.mimo_oracle searches the others")
    return cache_key("oracle-v3", simulated=simulated(cfg), setting=setting(cfg, ranges=False), code=(charged_chunk,),
                     grid=GRID_POINTS, golden=GOLDEN_ITERATIONS)


def event_hash(event: PlannedEvent) -> str:
    """Hash of one event's content: topology, disturbance (loads, trips, times) and references."""
    return content_hash(event.topology, event.disturbance.loads, event.disturbance.trips, event.refs)


@dataclass(frozen=True)
class Optimum:
    """The best gain found for an event and its cost."""

    mp: float
    J: float


class CostTable:
    """J(event, mp) for one env configuration, memoised and persisted.

    Args:
        cfg: The env configuration whose J this is (``per_gfm=False``).
        cache_dir: Folder of the on-disk cache (None: in memory only).
        executor: Runs the simulation chunks (default: here, in order); J does not
            depend on it, since every row of a batch is integrated on its own.
        batch: Rows per chunk (one batched simulation, one task).
    """

    def __init__(self, cfg: EnvConfig, cache_dir: Path | None = None, executor: Executor | None = None,
                 batch: int = MAX_BATCH):
        if isinstance(batch, bool) or not (isinstance(batch, int) and batch > 0):
            raise ValueError(f"batch must be a positive integer, got {batch!r}")
        self.cfg, self.executor, self.batch = cfg, executor, batch
        self.key = scoring_hash(cfg)
        self.path = None if cache_dir is None else Path(cache_dir) / f"oracle_{self.key}.json"
        self._store = SealedCache(self.path, self.key)
        self.evals: dict[str, dict[float, float]] = {}
        self.optima: dict[str, Optimum] = {}
        self.n_simulated = 0
        self._load()

    # -- persistence ---------------------------------------------------------------------
    def _load(self) -> None:
        def decode(data: dict[str, dict[str, Any]]) -> tuple[dict, dict]:
            return ({k: {float(m): float(j) for m, j in v} for k, v in data.get("evals", {}).items()},
                    {k: Optimum(float(m), float(j)) for k, (m, j) in data.get("optima", {}).items()})

        self.evals, self.optima = self._store.load_as(decode)

    def save(self) -> None:
        self._store.save({"optima": {k: [o.mp, o.J] for k, o in self.optima.items()},
                          "evals": {k: sorted(v.items()) for k, v in self.evals.items()}})

    # -- evaluation ----------------------------------------------------------------------
    def cost(self, requests: Iterable[tuple[PlannedEvent, float]]) -> np.ndarray:
        """J of each (event, mp), simulating only the pairs not seen before (batched per topology)."""
        requests = [(ev, float(mp)) for ev, mp in requests]
        keys = [event_hash(ev) for ev, _ in requests]
        todo: dict[tuple[str, float], tuple[PlannedEvent, float]] = {}
        for (ev, mp), k in zip(requests, keys):
            if mp not in self.evals.get(k, {}):
                todo[(k, mp)] = (ev, mp)
        for (k, mp), j in simulate_missing(self.cfg, todo, charged_chunk, self.executor, self.batch).items():
            self.evals.setdefault(k, {})[mp] = j
        self.n_simulated += len(todo)
        return np.array([self.evals[k][mp] for k, (_, mp) in zip(keys, requests)])

    def grid(self) -> np.ndarray:
        lo, hi = self.cfg.mp_range
        return np.linspace(lo, hi, GRID_POINTS)

    def optimum(self, events: Sequence[PlannedEvent]) -> list[Optimum]:
        """Each event's best gain and J (grid, then golden section; cached)."""
        lo, hi = self.cfg.mp_range
        keys = [f"{event_hash(ev)}@{lo!r},{hi!r}" for ev in events]
        new = list({k: ev for k, ev in zip(keys, events) if k not in self.optima}.items())
        if new:
            self._search(new)
            self.save()
        return [self.optima[k] for k in keys]

    def _search(self, items: list[tuple[str, PlannedEvent]]) -> None:
        g = self.grid()
        evs = [ev for _, ev in items]
        J = self.cost((ev, mp) for ev in evs for mp in g).reshape(len(evs), len(g))
        golden_refine(g, J, lambda gains: self.cost(zip(evs, gains)))
        lo, hi = self.cfg.mp_range
        for k, ev in items:
            inside = {m: j for m, j in self.evals[event_hash(ev)].items() if lo <= m <= hi}
            mp, j = min(inside.items(), key=lambda kv: (kv[1], kv[0]))
            self.optima[k] = Optimum(mp, j)

    def best_fixed_gains(self, lists: Sequence[Sequence[PlannedEvent]], golden_rounds: int = GOLDEN_ITERATIONS
                         ) -> list[Optimum]:
        """Per episode list, the fixed gain with the lowest total J over its events (the static
        oracle), and that total: grid, then ``golden_rounds`` of golden section on the sum,
        batched over lists."""
        g = self.grid()
        totals = np.array([[self.cost((ev, mp) for ev in events).sum() for mp in g] for events in lists])
        seen = [{float(m): float(t) for m, t in zip(g, row)} for row in totals]

        def total(gains: np.ndarray) -> np.ndarray:
            flat = self.cost((ev, mp) for events, mp in zip(lists, gains) for ev in events)
            sums, start = [], 0
            for events, mp, s in zip(lists, gains, seen):
                sums.append(flat[start:start + len(events)].sum())
                s[float(mp)] = float(sums[-1])
                start += len(events)
            return np.array(sums)

        golden_refine(g, totals, total, golden_rounds)
        self.save()
        return [Optimum(*(float(v) for v in min(s.items(), key=lambda kv: (kv[1], kv[0])))) for s in seen]


class SealedCache:
    """An oracle's on-disk memo: named sections of entries, each sealed with a hash of its content.

    The file (JSON) holds the cache's ``key`` (a hash of everything besides the event that
    sets J, the code included) and per section ``{entry: {"v": value, "seal": hash}}``,
    where the seal hashes the key, the section, the entry's name and its value. Loading
    verifies every entry: one that was edited or damaged is left out, named in a warning
    and set aside in ``<file>.rejected.json``, so the oracle computes it again. A file that
    does not parse or has another key is set aside whole (``<file>.corrupt``) and rebuilt.
    Writes are atomic (a temporary file, then a rename). ``path=None``: in memory only.
    """

    FORMAT = "gfm_env-oracle-cache-2"

    def __init__(self, path: Path | None, key: str):
        self.path, self.key = (None if path is None else Path(path)), key

    def _seal(self, section: str, name: str, value: Any) -> str:
        return content_hash(self.FORMAT, self.key, section, name, value)

    def load(self) -> dict[str, dict[str, Any]]:
        """The verified entries of every section (empty when there is no file)."""
        if self.path is None or not self.path.exists():
            return {}
        try:
            data = json.loads(self.path.read_text())
            if data.get("format") != self.FORMAT or data.get("key") != self.key:
                raise ValueError("format or key differs")
            sections = {str(sec): dict(entries) for sec, entries in data["sections"].items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
            bad = self.path.with_name(self.path.name + ".corrupt")
            logger.warning("oracle cache %s is unreadable (%s); moved to %s and rebuilt", self.path, err, bad.name)
            os.replace(self.path, bad)
            return {}
        good: dict[str, dict[str, Any]] = {}
        rejected: dict[str, dict[str, Any]] = {}
        for sec, entries in sections.items():
            for name, record in entries.items():
                ok = isinstance(record, dict) and record.get("seal") == self._seal(sec, name, record.get("v"))
                (good if ok else rejected).setdefault(sec, {})[name] = record.get("v") if ok else record
        if rejected:
            names = [f"{sec}/{name}" for sec, entries in rejected.items() for name in entries]
            aside = self.path.with_name(self.path.name + ".rejected.json")
            previous = json.loads(aside.read_text()) if aside.exists() else {}
            aside.write_text(json.dumps({**previous, **{n: rejected[n.split("/", 1)[0]][n.split("/", 1)[1]]
                                                        for n in names}}))
            logger.warning("oracle cache %s: %d entries do not match their seal (edited or damaged: %s%s); set "
                           "aside in %s and computed again", self.path, len(names), ", ".join(names[:3]),
                           " ..." if len(names) > 3 else "", aside.name)
        return good

    def load_as(self, decode: Callable[[dict[str, dict[str, Any]]], T]) -> T:
        """``decode`` of the verified entries (:meth:`load`). Entries that are sealed yet not
        what this version writes (``decode`` raises TypeError or ValueError) are dropped
        with a warning naming the file, and ``decode({})`` is returned: the oracle rebuilds."""
        try:
            return decode(self.load())
        except (TypeError, ValueError) as err:
            logger.warning("oracle cache %s has entries of another layout (%s); rebuilt", self.path, err)
            return decode({})

    def save(self, sections: dict[str, dict[str, Any]]) -> None:
        """Write every entry of ``sections`` with its seal."""
        if self.path is None:
            return
        data = {"format": self.FORMAT, "key": self.key,
                "sections": {sec: {name: {"v": value, "seal": self._seal(sec, name, value)}
                                   for name, value in entries.items()} for sec, entries in sections.items()}}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(json.dumps(data))
        os.replace(tmp, self.path)


def simulate_missing(cfg: EnvConfig, todo: dict[Hashable, tuple[PlannedEvent, Any]],
                     chunk_cost: Callable[[tuple], np.ndarray], executor: Executor | None, batch: int
                     ) -> dict[Hashable, float]:
    """J of each ``key: (event, setting)`` of ``todo``, the oracles' one evaluator.

    The pairs are grouped by topology (in ``todo``'s order) and cut into chunks of
    ``batch`` rows; each chunk is one task ``(cfg, topology, disturbances, settings,
    refs)`` of ``chunk_cost`` (:func:`charged_chunk` for gains, the vector oracle's
    ``action_chunk`` for action rows), run by ``executor``.
    """
    by_topology: dict[str, list[tuple[Hashable, PlannedEvent, Any]]] = {}
    for k, (ev, x) in todo.items():
        by_topology.setdefault(ev.topology, []).append((k, ev, x))
    chunks = [items[s:s + batch] for items in by_topology.values() for s in range(0, len(items), batch)]
    tasks = [(cfg, chunk[0][1].topology, [ev.disturbance for _, ev, _ in chunk], np.array([x for *_, x in chunk]),
              [ev.refs for _, ev, _ in chunk]) for chunk in chunks]
    out: dict[Hashable, float] = {}
    for chunk, J in zip(chunks, mapper(executor)(chunk_cost, tasks)):
        for (k, _, _), j in zip(chunk, J):
            out[k] = float(j)
    return out


def charged_chunk(task: tuple[EnvConfig, str, list, np.ndarray, list]) -> np.ndarray:
    """J the env charges for one batch ``(cfg, topology, disturbances, gains, refs)`` of one topology."""
    cfg, topology, disturbances, gains, refs = task
    sc = score(get_system(topology, cfg.model, cfg.grid), disturbances, gains, spec=cfg.cost, t_end=cfg.t_end,
               refs=refs)
    return charged_cost(sc, cfg.cost.weights, cfg.penalty, cfg.unstable_penalty)


def golden_section(a: np.ndarray, b: np.ndarray, f: Callable[[np.ndarray], np.ndarray], rounds: int,
                   reuse: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Golden-section search of n problems at once, on the brackets [a, b] (n,); returns the
    last brackets. Both oracles search with it.

    Args:
        a, b: The brackets' ends.
        f: Costs of k candidates per problem, (k, n) -> (k, n) (k = 2: both interior points;
            k = 1: the one new point); it records what it evaluates (the caller takes its
            optimum from those records, so the search returns only the brackets).
        rounds: Rounds; each shrinks every bracket by 0.618.
        reuse: Keep the interior point that stays inside the shrunk bracket, so a round
            simulates one new point (the scalar oracle: ``rounds`` + 2 evaluations). False
            simulates both interior points of each round afresh (``2 rounds`` evaluations):
            the vector oracle's recorded optima were searched that way, and reusing would
            move them (to other points at round-off distance, then other paths).
    """
    if not reuse:
        for _ in range(rounds):
            c, d = b - _INV_PHI * (b - a), a + _INV_PHI * (b - a)
            fc, fd = f(np.stack([c, d]))
            left = fc < fd  # the minimum lies in [a, d]
            a, b = np.where(left, a, c), np.where(left, d, b)
        return a, b
    c, d = b - _INV_PHI * (b - a), a + _INV_PHI * (b - a)
    fc, fd = f(np.stack([c, d]))
    for _ in range(rounds):
        left = fc < fd  # the minimum lies in [a, d]
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        new_c, new_d = b - _INV_PHI * (b - a), a + _INV_PHI * (b - a)
        fp = f(np.where(left, new_c, new_d)[None])[0]
        c, fc, d, fd = (np.where(left, new_c, d), np.where(left, fp, fd),
                        np.where(left, c, new_d), np.where(left, fc, fp))
    return a, b


def golden_refine(grid: np.ndarray, grid_costs: np.ndarray, f: Callable[[np.ndarray], np.ndarray],
                  rounds: int = GOLDEN_ITERATIONS) -> None:
    """Golden-section search (:func:`golden_section`) of n problems at once, each on the
    bracket around its best grid point.

    Args:
        grid: The gains tried first (m,).
        grid_costs: Their costs per problem (n, m).
        f: Costs of n gains, one per problem (n,) -> (n,); it records what it evaluates
            (the caller takes its optimum from those records).
        rounds: Golden-section rounds (each shrinks the bracket by 0.618).
    """
    best = np.argmin(grid_costs, axis=1)
    a = grid[np.maximum(best - 1, 0)]
    b = grid[np.minimum(best + 1, len(grid) - 1)]
    golden_section(a, b, lambda points: np.stack([f(p) for p in points]), rounds)
