"""The benchmark's protocol, apart from the study that runs it: the scenarios and the training
id, the budgets, the frozen evaluation lists, the roster's rollouts, the reach.

:mod:`gfm_env.experiments.benchmark` runs the steps; :mod:`gfm_env.experiments.byo` scores
a tuner of one's own on a finished benchmark's lists. Both read these definitions, so the
lists a tuner is added on are the lists the benchmark evaluated.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gfm_env.config import EnvConfig, make_config
from gfm_env.env import PlannedEvent, event_plan
from gfm_env.executor import Executor
from gfm_env.experiments.hpsearch import SearchBudget
from gfm_env.experiments.oracle import event_hash
from gfm_env.experiments.statistics import MIN_TASKS
from gfm_env.experiments.study import check_counts
from gfm_env.paper import N_EVENTS
from gfm_env.results import read_frame

logger = logging.getLogger(__name__)

#: Scenario -> (registered id, overrides): the paper's cases and the random mode, v3 rules.
SCENARIOS: dict[str, tuple[str, dict[str, Any]]] = {
    "case1": ("gfm_env/DroopTuningSwitching-v3", {"case": 1}),
    "case2": ("gfm_env/DroopTuningSwitching-v3", {"case": 2}),
    "case3": ("gfm_env/DroopTuningSwitching-v3", {"case": 3}),
    "random": ("gfm_env/DroopTuningRandom-v3", {}),
}
TRAIN_ID = "gfm_env/DroopTuningRandom-v3"
EVAL_SEED0 = 1000
#: Seeds of the training lanes the constants are fitted on (the stream SB3 trains on).
FIT_SEED0 = 0
#: The headline's baseline.
BASELINE = "tuned_constant"
#: Reach: the central 90 % of the training events' own best gains. A causal tuner chooses
#: before it sees the event, so it plays where most events want it; 1 event in 20 wants a gain
#: below the reach, 1 in 20 above (docs/benchmark.md gives the counts for a 98 % reach too).
REACH_QUANTILES = (0.05, 0.95)
#: Training episodes the reach is taken from, at every one of the 21 grid gains (the fits
#: themselves use every episode, at the grid gains around their minimum).
REACH_LISTS = 10
#: Grid points a fit's minimum keeps on each side, so its parabola and its bootstrap's stay
#: inside the gains evaluated (the bracket widens until they do).
FIT_MARGIN = 2
#: Seed of the constants' bootstrap over training episodes.
FIT_SEED = 0
#: Policies per evaluation task (one vector env of policies x lists rows).
POLICIES_PER_TASK = 8
#: Parallel processes by default: one per core, at most two (this project's machine).
DEFAULT_JOBS = min(2, os.cpu_count() or 1)
ALGOS = ("ppo", "sac", "td3", "a2c", "ddpg")


@dataclass(frozen=True)
class BenchmarkBudget:
    """Sizes of one benchmark run (all of it goes into the stamps).

    Attributes:
        train_events: Training events per SB3 run, equal for every algorithm.
        train_seeds: SB3 training seeds per algorithm.
        random_lists: Evaluation lists of the random mode (a bootstrap over lists needs >= 2).
        search: The tuning budget every tuner gets (:class:`~gfm_env.experiments.hpsearch.SearchBudget`).
        fit_lists: Training episodes the constants and the reach are fitted on: their events
            must be at least what every other tuner's search spends (equal budgets).
        checkpoint_every: Training events between the learning curve's points.
        n_events: Events per episode.
        val_lists: Validation episodes of the SB3 search (30 events each).
        algos: SB3 algorithms.
        tuners: Hand-written tuners (:data:`gfm_env.experiments.tuners.TUNERS`).
        scenarios: Evaluation scenarios.
        hyperparams: Per-algorithm settings fixed for search and training (the quick run's
            short rollouts), not searched.
    """

    train_events: int
    train_seeds: int
    random_lists: int
    search: SearchBudget
    fit_lists: int
    checkpoint_every: int
    n_events: int = N_EVENTS
    val_lists: int = 4
    algos: tuple[str, ...] = ("ppo", "sac", "td3", "a2c")
    tuners: tuple[str, ...] = ("relay_esc", "adaptive_relay_esc", "perturbation_esc", "bayes_opt")
    scenarios: tuple[str, ...] = tuple(SCENARIOS)
    hyperparams: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from gfm_env.experiments.tuners import check_tuners

        check_counts(self, "train_events", "train_seeds", "fit_lists", "checkpoint_every", "n_events", "val_lists")
        if "random" in self.scenarios and not (isinstance(self.random_lists, int) and
                                                self.random_lists >= MIN_TASKS):
            raise ValueError(f"random_lists must be an integer >= {MIN_TASKS} (the bootstrap resamples lists), "
                             f"got {self.random_lists!r}")
        unknown = sorted(set(self.scenarios) - set(SCENARIOS))
        if unknown or not self.scenarios:
            raise ValueError(f"scenarios must be among {sorted(SCENARIOS)}, got {unknown or 'none'}")
        unknown = sorted(set(self.algos) - set(ALGOS))
        if unknown:
            raise ValueError(f"unknown algorithm(s) {unknown}; the SB3 algorithms are {list(ALGOS)}")
        check_tuners(self.tuners)
        if not isinstance(self.search, SearchBudget):
            raise TypeError(f"search must be a SearchBudget, got {type(self.search).__name__}")
        if self.fit_lists * self.n_events < self.search.total_events():
            need = -(-self.search.total_events() // self.n_events)
            raise ValueError(f"fit_lists must give the constants at least the training events every tuner's search "
                             f"spends ({self.search.total_events():,}): fit_lists >= {need} episodes of "
                             f"{self.n_events} events, got {self.fit_lists}")


_SHORT = {"ppo": {"n_envs": 4, "n_steps": 8, "batch_size": 32}, "a2c": {"n_envs": 4, "n_steps": 4},
          "sac": {"n_envs": 4, "learning_starts": 32}, "td3": {"n_envs": 4, "learning_starts": 32},
          "ddpg": {"n_envs": 4, "learning_starts": 32}}
QUICK = BenchmarkBudget(train_events=96, train_seeds=2, random_lists=2, n_events=12, checkpoint_every=48,
                        search=SearchBudget(trials=2, events=48, rungs=2, seeds=2), fit_lists=12, val_lists=1,
                        algos=("ppo", "sac"), hyperparams=_SHORT)
FULL = BenchmarkBudget(train_events=5_000, train_seeds=5, random_lists=30, checkpoint_every=2_500,
                       search=SearchBudget(trials=8, events=2_400, rungs=3), fit_lists=200, val_lists=10)


def scenario_config(scenario: str, n_events: int, **overrides: Any) -> EnvConfig:
    """The env configuration of ``scenario`` (v3 rules)."""
    from gfm_env.experiments.rollouts import env_kwargs

    env_id, extra = SCENARIOS[scenario]
    return make_config(**env_kwargs(env_id, **extra, **overrides, n_events=n_events))


def list_seeds(budget: BenchmarkBudget, scenario: str) -> list[int]:
    """The distinct lists of a scenario: one per paper case (its lists are identical), else ``random_lists``."""
    return _seeds(scenario, budget.random_lists)


def _seeds(scenario: str, random_lists: int) -> list[int]:
    return [EVAL_SEED0] if scenario.startswith("case") else list(range(EVAL_SEED0, EVAL_SEED0 + random_lists))


def evaluation_lists(budget: BenchmarkBudget) -> dict[str, dict[int, tuple[PlannedEvent, ...]]]:
    """The evaluation lists of ``budget``: scenario -> list seed -> its planned events."""
    return _lists(budget.scenarios, budget.random_lists, budget.n_events)


@functools.lru_cache(maxsize=8)
def _lists(scenarios: tuple[str, ...], random_lists: int, n_events: int
           ) -> dict[str, dict[int, tuple[PlannedEvent, ...]]]:
    return {s: {seed: tuple(event_plan(scenario_config(s, n_events), seed)) for seed in _seeds(s, random_lists)}
            for s in scenarios}


def fit_plans(budget: BenchmarkBudget) -> list[list[PlannedEvent]]:
    cfg = make_config(**{**dict(SCENARIOS["random"][1]), **_train_kwargs(), "n_events": budget.n_events})
    return [event_plan(cfg, seed) for seed in range(FIT_SEED0, FIT_SEED0 + budget.fit_lists)]


def _train_kwargs() -> dict[str, Any]:
    from gfm_env.experiments.rollouts import env_kwargs

    return env_kwargs(TRAIN_ID)


@dataclass
class Entry:
    """One tuner of the evaluation.

    Attributes:
        agent: Its table name.
        policy: The tuner (an :class:`agents.base.Agent`, or a
            :class:`~gfm_env.experiments.rollouts.ModelRef` to an SB3 zip).
        train_seed: The SB3 training seed (-1: a tuner that does not train).
        train_events: Training events behind it: an SB3 checkpoint's (0: untrained), -1 for
            a hand-written tuner.
        final: An SB3 run's final model.
        cold: Untuned: no training event shaped it.
        overrides: Env arguments it needs (the per-topology constant observes the topology).
    """

    agent: str
    policy: Any
    train_seed: int = -1
    train_events: int = -1
    final: bool = False
    cold: bool = False
    overrides: dict[str, Any] = field(default_factory=dict)


def evaluate_roster(roster: list[Entry], plans: dict[str, dict[int, tuple[PlannedEvent, ...]]], n_events: int,
                    executor: Executor | None) -> list[dict[str, Any]]:
    """traces.csv's rows: every entry on every list of every scenario, in tasks of
    :data:`POLICIES_PER_TASK` policies (entries that need the same env arguments together)."""
    from gfm_env.executor import mapper
    from gfm_env.experiments.rollouts import Rollout, rollout_task

    tasks, index = [], []
    for scenario, scenario_plans in plans.items():
        env_id, extra = SCENARIOS[scenario]
        groups: dict[str, list[int]] = {}
        for k, entry in enumerate(roster):
            groups.setdefault(json.dumps(entry.overrides, sort_keys=True), []).append(k)
        for key, members in groups.items():
            for start in range(0, len(members), POLICIES_PER_TASK):
                chunk = members[start:start + POLICIES_PER_TASK]
                tasks.append(Rollout({str(k): roster[k].policy for k in chunk}, env_id, tuple(sorted(scenario_plans)),
                                     n_events, {**extra, **json.loads(key)}))
                index.append((scenario, chunk))
    rows = []
    for (scenario, chunk), traces in zip(index, mapper(executor)(rollout_task, tasks)):
        seeds = sorted(plans[scenario])
        for k in chunk:
            entry, tr = roster[k], traces[str(k)]
            for i, list_seed in enumerate(seeds):
                for t in range(n_events):
                    rows.append({"agent": entry.agent, "train_seed": entry.train_seed,
                                 "train_events": entry.train_events, "final": entry.final, "cold": entry.cold,
                                 "scenario": scenario, "list_seed": list_seed, "event": t,
                                 "topology": tr.topology[i, t],
                                 "event_hash": event_hash(plans[scenario][list_seed][t]), "mp": tr.mp[i, t],
                                 "J": tr.J[i, t], "stable": bool(tr.stable[i, t])})
    logger.info("evaluation: %d policies in %d tasks", len(roster), len(tasks))
    return rows


def budget_of(out: Path) -> BenchmarkBudget:
    """The budget a finished benchmark's run record holds.

    Raises:
        gfm_env.provenance.ProvenanceError: The run record is missing or damaged.
    """
    from gfm_env.experiments.study import read_run_record

    b = dict(read_run_record(Path(out) / "run.json")["budget"])
    b["search"] = SearchBudget(**b["search"])
    for key in ("algos", "tuners", "scenarios"):
        b[key] = tuple(b[key])
    return BenchmarkBudget(**b)


def reach(constants_csv: Path) -> tuple[float, float]:
    """The reach interval [pu] a constants file holds."""
    constants = read_frame(constants_csv).set_index("name")["mp"]
    return float(constants["reach_low"]), float(constants["reach_high"])


def stable_in_reach(evals: dict[float, float], low: float, high: float, penalty: float) -> bool:
    """Whether any gain tried within [low, high] kept the event stable (cost below ``penalty``).

    The oracle's grid has a point every 0.00095 pu, so a reach of a grid step or more holds
    at least one tried gain; a narrower one is judged at its nearest tried gain.
    """
    inside = [j for m, j in evals.items() if low <= m <= high]
    if not inside:
        inside = [min(evals.items(), key=lambda kv: min(abs(kv[0] - low), abs(kv[0] - high)))[1]]
    return any(j < penalty for j in inside)


def plain_budget(budget: BenchmarkBudget) -> dict[str, Any]:
    return json.loads(json.dumps(dataclasses.asdict(budget)))
