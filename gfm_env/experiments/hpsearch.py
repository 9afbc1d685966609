"""Hyperparameter search with one budget for every tuner: random configurations, successive halving.

The benchmark's equal-priors rule needs the hand-written tuners (relay ESC and its
variants, Bayesian optimisation) and the SB3 algorithms to be tuned the same way, on the
same training events, with the same budget. This module is that one way:

- ``trials`` configurations are drawn from the tuner's search space (seeded);
- they run in ``rungs`` rounds; each round gives every surviving configuration another
  ``events / rungs`` training events and scores it, and keeps the best
  ``ceil(n / reduction)`` (synchronous successive halving, Jamieson & Talwalkar 2016;
  ASHA, :mod:`gfm_env.experiments.tune`, is its asynchronous form);
- each configuration runs as ``seeds`` replicates (an SB3 algorithm: that many training
  seeds; a hand-written tuner: that many disjoint blocks of training episodes), and a
  round ranks by the mean of their scores, so a configuration that diverges on one seed
  cannot win on another's lucky validation score;
- a configuration that survives every round has seen ``events`` training events per
  replicate; the best of those is the result (ties: the lower trial number).

What "training events" and "score" mean is the tuner's: an SB3 algorithm trains on them
and is scored on validation episodes (the mean J of its deterministic policy); a
hand-written tuner has nothing to train, so it is scored on the training episodes
themselves (its mean ΣJ per episode over all the rounds it ran). Either way the search
never sees an evaluation list. Synchronous halving is deterministic: the survivors of a
round do not depend on which trial finished first, so a search is reproducible on any
executor. Every round's trials are one task each on the executor.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gfm_env.executor import Executor, mapper

#: A search space: name -> ("uniform" | "loguniform", low, high), ("int", low, high) or ("choice", [values]).
Space = dict[str, tuple]


@dataclass(frozen=True)
class SearchBudget:
    """How much a search may spend (the same for every tuner of a benchmark).

    Attributes:
        trials: Configurations drawn.
        events: Training events a configuration that survives every round has seen, per replicate.
        rungs: Rounds of successive halving.
        reduction: Each round keeps the best ``ceil(n / reduction)``.
        seed: Seed of the configuration draws (and the first training seed of an SB3 search).
        seeds: Replicates each configuration is scored on (training seeds, or blocks of
            training episodes); a round ranks by their mean score.
    """

    trials: int
    events: int
    rungs: int = 3
    reduction: int = 2
    seed: int = 0
    seeds: int = 1

    def __post_init__(self) -> None:
        for name, low in (("trials", 1), ("events", 1), ("rungs", 1), ("reduction", 2), ("seed", 0), ("seeds", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, int) and value >= low):
                raise ValueError(f"search {name} must be an integer >= {low}, got {value!r}")
        if self.events < self.rungs:
            raise ValueError(f"search events ({self.events}) must be at least one per rung ({self.rungs})")

    def rung_events(self) -> list[int]:
        """Training events a configuration has seen after each round (cumulative)."""
        return [round(self.events * (r + 1) / self.rungs) for r in range(self.rungs)]

    def total_events(self) -> int:
        """Training events the whole search spends (every replicate of every survivor of every round)."""
        alive, total, done = self.trials, 0, 0
        for target in self.rung_events():
            total += alive * (target - done)
            done = target
            alive = math.ceil(alive / self.reduction)
        return total * self.seeds


def sample_configs(space: Space, n: int, seed: int) -> list[dict[str, Any]]:
    """``n`` configurations drawn from ``space`` with a generator seeded ``seed``.

    Raises:
        ValueError: An entry of ``space`` of an unknown kind.
    """
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        config: dict[str, Any] = {}
        for key, (kind, *args) in space.items():
            if kind == "uniform":
                config[key] = float(rng.uniform(*args))
            elif kind == "loguniform":
                config[key] = float(np.exp(rng.uniform(np.log(args[0]), np.log(args[1]))))
            elif kind == "int":
                config[key] = int(rng.integers(args[0], args[1] + 1))
            elif kind == "choice":
                value = args[0][int(rng.integers(len(args[0])))]
                config[key] = value.item() if isinstance(value, np.generic) else value
            else:
                raise ValueError(f"search space entry {key!r} has unknown kind {kind!r}")
        out.append(config)
    return out


#: A round's task: (trial number, configuration, events seen before, events after, replicate)
#: -> score (lower is better). It must be a module-level function, so that a process pool can run it.
RoundTask = Callable[[tuple[int, dict[str, Any], int, int, int]], float]


def successive_halving(configs: Sequence[dict[str, Any]], budget: SearchBudget, task: RoundTask,
                       executor: Executor | None = None, accumulate: bool = False,
                       wrap: Callable[[tuple], Any] | None = None) -> tuple[int, list[dict[str, Any]]]:
    """Run the rounds (module docstring); returns the best trial and one row per trial and round.

    Args:
        configs: The drawn configurations (trial k is ``configs[k]``).
        budget: Rounds, events per round and the reduction.
        task: Scores one configuration on one round (:data:`RoundTask`).
        executor: Runs each round's tasks (default: here, in order).
        accumulate: Rank by the events-weighted mean of a trial's round scores so far (a
            tuner scored on each round's new training episodes) instead of its latest
            score (a model trained further each round and scored on validation episodes).
        wrap: Turns the (trial, config, before, after, replicate) tuple into the task's
            argument (to add what the task needs besides, say the env id).

    Each row: ``trial``, ``rung`` (1-based), ``events`` (seen by then, per replicate),
    ``score`` (this round's, the mean over replicates), ``score_<r>`` (replicate r's),
    ``rank_score`` (what the round ranked by; a non-finite score ranks last) and
    ``config/<key>`` for every hyperparameter.
    """
    alive = list(range(len(configs)))
    rows: list[dict[str, Any]] = []
    done = 0
    weighted: dict[int, float] = dict.fromkeys(alive, 0.0)
    rank: dict[int, float] = {}
    for rung, target in enumerate(budget.rung_events(), start=1):
        args = [(k, dict(configs[k]), done, target, r) for k in alive for r in range(budget.seeds)]
        flat = mapper(executor)(task, [wrap(a) if wrap else a for a in args])
        for i, k in enumerate(alive):
            each = [float(x) if math.isfinite(float(x)) else math.inf
                    for x in flat[i * budget.seeds:(i + 1) * budget.seeds]]
            score = float(np.mean(each))
            weighted[k] += score * (target - done)
            rank[k] = weighted[k] / target if accumulate else score
            rows.append({"trial": k, "rung": rung, "events": target, "score": score,
                         **({f"score_{r}": x for r, x in enumerate(each)} if budget.seeds > 1 else {}),
                         "rank_score": rank[k], **{f"config/{key}": value for key, value in configs[k].items()}})
        done = target
        if rung < budget.rungs:
            keep = math.ceil(len(alive) / budget.reduction)
            alive = sorted(sorted(alive, key=lambda k: (rank[k], k))[:keep])
    best = min(alive, key=lambda k: (rank[k], k))
    return best, rows
