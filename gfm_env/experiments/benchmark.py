"""Benchmark v3: does anything beat a well-chosen constant? Relay ESC, its variants, Bayesian
optimisation and SB3 policies, with equal priors, against the baselines a reviewer asks for.

Protocol (``gfm-env benchmark``, a :class:`~gfm_env.experiments.study.Study`: every step
stamped and resumable; the v3 env rules, so no progress clock in the observation):

1. **Lists** (``lists.csv``): the evaluation episodes. Per paper case one list (the case's
   event is the paper's repeatable pulse, so every seed gives the same list: identical
   lists are one task); in random mode ``random_lists`` lists seeded from
   :data:`EVAL_SEED0` (>= 30 in the full run). Training (seeds from 0), SB3's own
   evaluation (10,000) and the search's validation (20,000) never see them.
2. **Constants** (``train_costs.csv``, ``constants.csv``): the training events (the first
   episodes of ``fit_lists`` training lanes, the stream the SB3 runs train on) at the 21
   grid gains; the *tuned constant* (the gain with the lowest total J on them, refined by
   golden section), the *per-topology constant* (the same per topology; the policy sees the
   topology), and the *reach*: the central 90 % of the training events' own best gains, the
   gains a causal tuner, which sees an event only after it has chosen, could be led to play.
3. **Oracle** (``oracle.csv``, ``static_oracle.csv``): every listed event's own best gain
   (:mod:`gfm_env.experiments.oracle`) and each list's best fixed gain in hindsight; each event marked
   ``stable_in_reach`` (stable at some grid gain inside the reach) and ``stable_somewhere``.
   Events unstable at every gain in reach are reported apart.
4. **Search** (``search.csv``, ``tuned.json``): every tuner's hyperparameters by the same
   search with the same budget (:mod:`gfm_env.experiments.hpsearch`: ``search.trials``
   random configurations, successive halving over ``search.rungs`` rounds to
   ``search.events`` training events). Hand-written tuners (:mod:`gfm_env.experiments.tuners`)
   are scored on training episodes; SB3 algorithms train on the training stream and are
   scored on validation episodes (:func:`gfm_env.experiments.tune.search_rl`; gamma, 0
   among its values, is searched like the rest).
5. **Training** (``training.csv``): each algorithm's tuned configuration, ``train_seeds``
   seeds x ``train_events`` events, checkpoints (0 events, the untrained policy, then
   every ``checkpoint_every``) for the learning curve.
6. **Evaluation** (``traces.csv``): every tuner on every distinct list, cold (untuned:
   the paper's relay ESC, library defaults, the midpoint, the untrained policies) and warm
   (tuned, fitted, trained).
7. **Episodes** (``episodes.csv``): per agent, training seed, checkpoint, scenario and list:
   ΣJ, the regret against the tuned constant (the headline: ΣJ - ΣJ of the tuned constant
   on the same list), dynamic regret against each event's optimum, static regret against
   the list's best fixed gain, each with and without the unavoidable events.
8. **Report** (``summary.csv``, ``learning_curve.csv``, figures; then ``benchmark.md``):
   IQM with 95 % two-level bootstrap CIs over lists and seeds
   (:func:`gfm_env.experiments.statistics.replicated_estimates`), P(a run beats the tuned
   constant on a list) with its CI, "with confidence" only where that CI excludes 0.5.

Command line::

    gfm-env benchmark --quick                      # smoke run, under 2 minutes
    gfm-env benchmark --full                       # the headline run (benchmarks/v3/)
    gfm-env benchmark --report --out benchmarks/v3 --readme README.md
    gfm-env benchmark --add mypkg.tuners:MyTuner --out results/mine   # your tuner on the frozen lists
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gfm_env import executor as executors
from gfm_env.config import EnvConfig, make_config
from gfm_env.env import PlannedEvent, event_plan
from gfm_env.evaluate import unstable_cost
from gfm_env.executor import Executor
from gfm_env.experiments.flags import check_out, locked, require_positive
from gfm_env.experiments.hpsearch import SearchBudget
from gfm_env.experiments.oracle import CostTable, event_hash
from gfm_env.experiments.statistics import MIN_TASKS
from gfm_env.experiments.study import Step, Study
from gfm_env.paper import MP_RANGE, N_EVENTS
from gfm_env.provenance import BENCHMARK, REPORT, SIMULATION, ProvenanceError, content_hash
from gfm_env.results import read_csv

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
#: Golden-section rounds of the constants' fits (the 21-point grid's bracket to 4e-5 pu).
FIT_GOLDEN_ROUNDS = 8
#: Policies per evaluation task (one vector env of policies x lists rows).
POLICIES_PER_TASK = 8
#: Parallel processes by default: one per core, at most two (this project's machine).
DEFAULT_JOBS = min(2, os.cpu_count() or 1)
ALGOS = ("ppo", "sac", "td3", "a2c", "ddpg")
README_BEGIN = "<!-- benchmark:begin (generated by gfm-env benchmark --report --readme README.md) -->"
README_END = "<!-- benchmark:end -->"


@dataclass(frozen=True)
class BenchmarkBudget:
    """Sizes of one benchmark run (all of it goes into the stamps).

    Attributes:
        train_events: Training events per SB3 run, equal for every algorithm.
        train_seeds: SB3 training seeds per algorithm.
        random_lists: Evaluation lists of the random mode (a bootstrap over lists needs >= 2).
        search: The tuning budget every tuner gets (:class:`~gfm_env.experiments.hpsearch.SearchBudget`).
        fit_lists: Training episodes the constants and the reach are fitted on.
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

        for name in ("train_events", "train_seeds", "fit_lists", "checkpoint_every", "n_events", "val_lists"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, int) and value > 0):
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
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


_SHORT = {"ppo": {"n_envs": 4, "n_steps": 8, "batch_size": 32}, "a2c": {"n_envs": 4, "n_steps": 4},
          "sac": {"n_envs": 4, "learning_starts": 32}, "td3": {"n_envs": 4, "learning_starts": 32},
          "ddpg": {"n_envs": 4, "learning_starts": 32}}
QUICK = BenchmarkBudget(train_events=96, train_seeds=2, random_lists=2, n_events=12, checkpoint_every=48,
                        search=SearchBudget(trials=2, events=48, rungs=2), fit_lists=2, val_lists=1,
                        algos=("ppo", "sac"), hyperparams=_SHORT)
FULL = BenchmarkBudget(train_events=5_000, train_seeds=5, random_lists=30, checkpoint_every=2_500,
                       search=SearchBudget(trials=8, events=2_400, rungs=3), fit_lists=10)


def scenario_config(scenario: str, n_events: int, **overrides: Any) -> EnvConfig:
    """The env configuration of ``scenario`` (v3 rules)."""
    from gfm_env.experiments.rollouts import env_kwargs

    env_id, extra = SCENARIOS[scenario]
    return make_config(**env_kwargs(env_id, **extra, **overrides, n_events=n_events))


def list_seeds(budget: BenchmarkBudget, scenario: str) -> list[int]:
    """The distinct lists of a scenario: one per paper case (its lists are identical), else ``random_lists``."""
    return [EVAL_SEED0] if scenario.startswith("case") else list(range(EVAL_SEED0, EVAL_SEED0 + budget.random_lists))


def evaluation_lists(budget: BenchmarkBudget) -> dict[str, dict[int, tuple[PlannedEvent, ...]]]:
    """The evaluation lists of ``budget``: scenario -> list seed -> its planned events."""
    return _lists(budget.scenarios, budget.random_lists, budget.n_events)


@functools.lru_cache(maxsize=8)
def _lists(scenarios: tuple[str, ...], random_lists: int, n_events: int
           ) -> dict[str, dict[int, tuple[PlannedEvent, ...]]]:
    seeds = {s: [EVAL_SEED0] if s.startswith("case") else list(range(EVAL_SEED0, EVAL_SEED0 + random_lists))
             for s in scenarios}
    return {s: {seed: tuple(event_plan(scenario_config(s, n_events), seed)) for seed in seeds[s]} for s in scenarios}


def _fit_plans(budget: BenchmarkBudget) -> list[list[PlannedEvent]]:
    cfg = make_config(**{**dict(SCENARIOS["random"][1]), **_train_kwargs(), "n_events": budget.n_events})
    return [event_plan(cfg, seed) for seed in range(FIT_SEED0, FIT_SEED0 + budget.fit_lists)]


def _train_kwargs() -> dict[str, Any]:
    from gfm_env.experiments.rollouts import env_kwargs

    return env_kwargs(TRAIN_ID)


class Benchmark(Study):
    """One benchmark run in ``out`` with ``budget`` (the module docstring's steps).

    Every step's work is a list of independent tasks on the executor (the oracle's
    simulation chunks, one task per search trial and round, per training run, per chunk of
    :data:`POLICIES_PER_TASK` policies and scenario); results do not depend on the executor,
    and the stamps do not name it, so a run interrupted on one resumes on another.
    """

    def __init__(self, out: Path, budget: BenchmarkBudget, force: bool = False, executor: Executor | None = None,
                 jobs: int = DEFAULT_JOBS):
        super().__init__(Path(out), force=force, executor=executor, jobs=jobs)
        self.kind = "benchmark-v3"
        self.budget = budget

    # -- what defines it -----------------------------------------------------------------------
    @property
    def plans(self) -> dict[str, dict[int, tuple[PlannedEvent, ...]]]:
        return evaluation_lists(self.budget)

    def lists_hash(self) -> str:
        return content_hash([[s, seed, [event_hash(e) for e in plan]] for s in sorted(self.plans)
                             for seed, plan in sorted(self.plans[s].items())])

    def _scoring(self) -> str:
        cfg = scenario_config("random", self.budget.n_events)
        return content_hash(cfg.model, cfg.cost, cfg.t_end, cfg.penalty)

    def record_fields(self) -> dict[str, Any]:
        return {"budget": _plain_budget(self.budget), "train_id": TRAIN_ID}

    def steps(self) -> list[Step]:
        b = self.budget
        sizes = {"n_events": b.n_events, "scenarios": list(b.scenarios), "random_lists": b.random_lists}
        return [
            Step("lists", ("lists.csv",), self.write_lists, lambda: {**sizes, "lists": self.lists_hash()}),
            Step("constants", ("train_costs.csv", "constants.csv"), self.fit_constants,
                 lambda: {"fit_lists": b.fit_lists, "n_events": b.n_events, "scoring": self._scoring(),
                          "reach_quantiles": list(REACH_QUANTILES), "golden_rounds": FIT_GOLDEN_ROUNDS},
                 code=(*SIMULATION, "benchmark")),
            Step("oracle", ("oracle.csv", "static_oracle.csv"), self.oracle, lambda: {"scoring": self._scoring()},
                 reads=("lists.csv", "constants.csv"), code=(*SIMULATION, "benchmark")),
            Step("search", ("search.csv", "tuned.json", *(f"tuned_{a}.yml" for a in b.algos)), self.search,
                 lambda: {"search": dataclasses.asdict(b.search), "tuners": list(b.tuners), "algos": list(b.algos),
                          "val_lists": b.val_lists, "n_events": b.n_events, "hyperparams": b.hyperparams,
                          "train_id": TRAIN_ID}, code=BENCHMARK),
            Step("training", ("training.csv",), self.train,
                 lambda: {"train_events": b.train_events, "train_seeds": b.train_seeds,
                          "checkpoint_every": b.checkpoint_every, "hyperparams": b.hyperparams}, reads=("tuned.json",),
                 code=BENCHMARK),
            Step("evaluation", ("traces.csv",), self.evaluate, lambda: {"n_events": b.n_events},
                 reads=("lists.csv", "constants.csv", "tuned.json", "training.csv"), code=BENCHMARK),
            Step("episodes", ("episodes.csv", "case_traces.csv"), self.episodes, dict,
                 reads=("traces.csv", "oracle.csv", "static_oracle.csv"), code=REPORT),
            Step("report", ("summary.csv", "learning_curve.csv", "learning_curve.png", "benchmark_droop_cost.png"),
                 self.report, dict, reads=("episodes.csv", "case_traces.csv"), code=REPORT),
        ]

    def run(self) -> dict[str, Any]:
        record = super().run()
        from gfm_env.experiments.benchmark_report import write_markdown

        write_markdown(self.out)
        return record

    # -- 1. lists --------------------------------------------------------------------------------
    def write_lists(self) -> None:
        rows = [{"scenario": s, "list_seed": seed, "event": t, "topology": e.topology,
                 "disturbance": e.disturbance.name, "event_hash": event_hash(e),
                 **{f"ref_{k}": v for k, v in e.refs.items()}}
                for s, plans in self.plans.items() for seed, plan in plans.items() for t, e in enumerate(plan)]
        self.write_csv("lists.csv", rows)

    # -- 2. constants ------------------------------------------------------------------------------
    def fit_constants(self) -> None:
        cfg = scenario_config("random", self.budget.n_events)
        table = CostTable(cfg, self.out / "oracle_cache", executor=self.executor)
        lists = _fit_plans(self.budget)
        events = [e for plan in lists for e in plan]
        grid = table.grid()
        J = table.cost((e, mp) for e in events for mp in grid).reshape(len(events), len(grid))
        rows = []
        for seed, plan in zip(range(FIT_SEED0, FIT_SEED0 + len(lists)), lists):
            for t, e in enumerate(plan):
                rows.append({"list_seed": seed, "event": t, "topology": e.topology, "disturbance": e.disturbance.name,
                             "event_hash": event_hash(e)})
        for row, costs in zip(rows, J):
            row.update({f"J@{mp:.6f}": float(j) for mp, j in zip(grid, costs)})
        self.write_csv("train_costs.csv", rows)
        tuned = table.best_fixed_gains([events], golden_rounds=FIT_GOLDEN_ROUNDS)[0]
        by_topology = {t: [e for e in events if e.topology == t] for t in sorted({e.topology for e in events})}
        per_topology = table.best_fixed_gains(list(by_topology.values()), golden_rounds=FIT_GOLDEN_ROUNDS)
        penalty = unstable_cost(cfg.cost.weights)
        best = np.array([grid[int(np.argmin(row))] for row in J if row.min() < penalty])
        low, high = (float(np.quantile(best, q, method="lower" if q < 0.5 else "higher")) for q in REACH_QUANTILES)
        out = [{"name": BASELINE, "topology": "all", "mp": tuned.mp, "J_total": tuned.J, "n_events": len(events),
                "quantile": ""}]
        out += [{"name": "topology_constant", "topology": t, "mp": o.mp, "J_total": o.J, "n_events": len(evs),
                 "quantile": ""} for (t, evs), o in zip(by_topology.items(), per_topology)]
        out += [{"name": name, "topology": "all", "mp": mp, "J_total": "", "n_events": len(best), "quantile": q}
                for name, mp, q in (("reach_low", low, REACH_QUANTILES[0]), ("reach_high", high, REACH_QUANTILES[1]))]
        self.write_csv("constants.csv", out)
        logger.info("constants: tuned %.5f, per topology %s, reach [%.5f, %.5f] (%d simulations)", tuned.mp,
                    {t: round(o.mp, 5) for t, o in zip(by_topology, per_topology)}, low, high, table.n_simulated)

    # -- 3. oracle -------------------------------------------------------------------------------------
    def oracle(self) -> None:
        cfg = scenario_config("random", self.budget.n_events)
        table = CostTable(cfg, self.out / "oracle_cache", executor=self.executor)
        flat = [e for plans in self.plans.values() for plan in plans.values() for e in plan]
        table.optimum(flat)  # every scenario's events in one search, so each round's chunks run side by side
        low, high = reach(self.path("constants.csv"))
        penalty = unstable_cost(cfg.cost.weights)
        rows, static_rows = [], []
        for scenario, plans in self.plans.items():
            seeds = sorted(plans)
            static = table.best_fixed_gains([list(plans[s]) for s in seeds])
            for s, st in zip(seeds, static):
                static_rows.append({"scenario": scenario, "list_seed": s, "mp_fixed": st.mp, "J_total": st.J})
                for t, (e, o) in enumerate(zip(plans[s], table.optimum(list(plans[s])))):
                    seen = table.evals[event_hash(e)]
                    rows.append({"scenario": scenario, "list_seed": s, "event": t, "topology": e.topology,
                                 "disturbance": e.disturbance.name, "event_hash": event_hash(e), "mp_star": o.mp,
                                 "J_star": o.J, "stable_somewhere": any(j < penalty for j in seen.values()),
                                 "stable_in_reach": stable_in_reach(seen, low, high, penalty)})
        self.write_csv("oracle.csv", rows)
        self.write_csv("static_oracle.csv", static_rows)
        logger.info("oracle: %d events, %d simulations", len(rows), table.n_simulated)

    # -- 4. search -------------------------------------------------------------------------------------
    def search(self) -> None:
        from gfm_env.experiments.hpsearch import sample_configs, successive_halving
        from gfm_env.experiments.tune import search_rl
        from gfm_env.experiments.tuners import TUNERS, as_plain, round_task

        b = self.budget
        rows, tuned = [], {}
        for name in b.tuners:
            configs = [as_plain(c) for c in sample_configs(TUNERS[name].space, b.search.trials, b.search.seed)]
            best, trials = successive_halving(configs, b.search, round_task, self.executor, accumulate=True,
                                              wrap=lambda a, name=name: (a, name, TRAIN_ID, b.n_events, {}))
            rows += [{"tuner": name, **_flat_config(r)} for r in trials]
            tuned[name] = {"config": configs[best], "trial": best, "score": _final_score(trials, best)}
            logger.info("search %s: trial %d %s", name, best, configs[best])
        for algo in b.algos:
            config, trials = search_rl(algo, TRAIN_ID, b.search, self.out / "search" / algo, self.executor,
                                       b.val_lists, 30, b.hyperparams.get(algo, {}))
            best = min((r for r in trials if r["rung"] == b.search.rungs), key=lambda r: (r["score"], r["trial"]))
            rows += [{"tuner": algo, **_flat_config(r)} for r in trials]
            tuned[algo] = {"config": config, "trial": best["trial"], "score": best["score"]}
            logger.info("search %s: trial %d %s", algo, best["trial"], config)
        self.write_csv("search.csv", rows)
        self.path("tuned.json").write_text(json.dumps({"search": dataclasses.asdict(b.search),
                                                       "events_per_tuner": b.search.total_events(),
                                                       "tuned": tuned}, indent=1))
        write_zoo_yamls(self.out, b, tuned)

    def tuned(self) -> dict[str, Any]:
        return json.loads(self.path("tuned.json").read_text())["tuned"]

    # -- 5. training -----------------------------------------------------------------------------------
    def run_dirs(self) -> list[tuple[str, int, Path]]:
        return [(algo, seed, self.out / "rl" / f"{algo}_s{seed}") for algo in self.budget.algos
                for seed in range(self.budget.train_seeds)]

    def train(self) -> None:
        from gfm_env.experiments.training import TrainRun, checkpoints, train_task
        from gfm_env.provenance import read_sidecar

        b, tuned = self.budget, self.tuned()
        tasks = [TrainRun(algo, seed, str(path), b.train_events, TRAIN_ID, b.checkpoint_every,
                          {**tuned[algo]["config"], **b.hyperparams.get(algo, {})}, self.force)
                 for algo, seed, path in self.run_dirs()]
        list(self.executor.map(train_task, tasks))
        rows = []
        for algo, seed, path in self.run_dirs():
            record = read_sidecar(path / "final.zip") or {}
            points = [(e, read_sidecar(p)["sha256"]) for e, p in checkpoints(path / "checkpoints")]
            rows.append({"algo": algo, "train_seed": seed, "events": record.get("events"),
                         "updates": record.get("updates"), "final_sha256": record.get("sha256"),
                         "checkpoints": json.dumps(points)})
        self.write_csv("training.csv", rows)

    # -- 6. evaluation ---------------------------------------------------------------------------------
    def roster(self) -> list[Entry]:
        """Every tuner the benchmark evaluates (:class:`Entry`): the baselines, each
        hand-written tuner cold and tuned, and each SB3 run's checkpoints and final model."""
        from agents import FixedGain, Oracle
        from gfm_env.experiments.rollouts import ModelRef
        from gfm_env.experiments.training import checkpoints
        from gfm_env.experiments.tuners import cold, tuned
        from gfm_env.provenance import read_sidecar, verified

        constants = read_csv(self.path("constants.csv"))
        mp_tc = next(float(r["mp"]) for r in constants if r["name"] == BASELINE)
        per_topology = {r["topology"]: float(r["mp"]) for r in constants if r["name"] == "topology_constant"}
        for t in ("S1", "S2", "S3", "S4"):
            per_topology.setdefault(t, mp_tc)  # a topology the training events never met keeps the tuned gain
        roster = [Entry("midpoint", FixedGain(0.5 * sum(MP_RANGE)), cold=True),
                  Entry(BASELINE, FixedGain(mp_tc)),
                  Entry("topology_constant", Oracle(per_topology), overrides={"observe_topology": True})]
        found = self.tuned()
        for name in self.budget.tuners:
            roster.append(Entry(name, cold(name), cold=True))
            roster.append(Entry(f"{name}_tuned", tuned(name, found[name]["config"])))
        for algo, seed, path in self.run_dirs():
            final = verified(path / "final.zip")
            for events, ckpt in checkpoints(path / "checkpoints"):
                roster.append(Entry(algo, ModelRef(algo, str(verified(ckpt))), train_seed=seed, train_events=events,
                                    cold=events == 0))
            roster.append(Entry(algo, ModelRef(algo, str(final)), train_seed=seed,
                                train_events=int(read_sidecar(final)["events"]), final=True))
        return roster

    def evaluate(self) -> None:
        rows = evaluate_roster(self.roster(), self.plans, self.budget.n_events, self.executor)
        self.write_csv("traces.csv", rows)

    # -- 7-8. episodes and report ------------------------------------------------------------------
    def episodes(self) -> None:
        from gfm_env.experiments.benchmark_report import episode_rows

        self.write_csv("episodes.csv", episode_rows(self.out, penalty=unstable_cost(
            scenario_config("random", 1).cost.weights)))

    def report(self) -> None:
        from gfm_env.experiments.benchmark_report import write_report

        write_report(self.out)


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


def rebuild_report(out: Path) -> Path:
    """The report step again, from the result files alone (the episodes and the case traces),
    its outputs sealed as the run seals them, then ``benchmark.md``; returns it. What
    ``gfm-env benchmark --report`` does: no simulation, no training."""
    from gfm_env.experiments.benchmark_report import write_markdown
    from gfm_env.provenance import seal

    bench = Benchmark(Path(out), budget_of(out))
    step = next(s for s in bench.steps() if s.name == "report")
    stamp = bench.stamp(step)
    step.run()
    for name in step.outputs:
        seal(bench.path(name), stamp)
    return write_markdown(out)


def write_zoo_yamls(out: Path, budget: BenchmarkBudget, tuned: dict[str, Any]) -> None:
    """``tuned_<algo>.yml``: each SB3 algorithm's searched configuration in the rl-baselines3-zoo
    layout, keyed by the training id (``python -m rl_zoo3.train -conf tuned_ppo.yml`` reads it)."""
    import yaml

    from gfm_env.experiments.training import load_hyperparams

    for algo in budget.algos:
        entry = {**load_hyperparams(algo, TRAIN_ID), **budget.hyperparams.get(algo, {}), **tuned[algo]["config"],
                 "n_timesteps": budget.train_events}
        header = (f"# rl-baselines3-zoo layout, written by gfm-env benchmark: {algo} on {TRAIN_ID}, the best of "
                  f"{budget.search.trials} configurations (successive halving to {budget.search.events:,} training "
                  f"events; validation cost {tuned[algo]['score']:.4g}).\n")
        (Path(out) / f"tuned_{algo}.yml").write_text(header + yaml.safe_dump({TRAIN_ID: entry}, sort_keys=False))


def reach(constants_csv: Path) -> tuple[float, float]:
    """The reach interval [pu] a constants file holds."""
    rows = {r["name"]: float(r["mp"]) for r in read_csv(constants_csv) if r["name"].startswith("reach_")}
    return rows["reach_low"], rows["reach_high"]


def stable_in_reach(evals: dict[float, float], low: float, high: float, penalty: float) -> bool:
    """Whether any gain tried within [low, high] kept the event stable (cost below ``penalty``).

    The oracle's grid has a point every 0.00095 pu, so a reach of a grid step or more holds
    at least one tried gain; a narrower one is judged at its nearest tried gain.
    """
    inside = [j for m, j in evals.items() if low <= m <= high]
    if not inside:
        inside = [min(evals.items(), key=lambda kv: min(abs(kv[0] - low), abs(kv[0] - high)))[1]]
    return any(j < penalty for j in inside)


def _flat_config(row: dict[str, Any]) -> dict[str, Any]:
    config = {k.split("/", 1)[1]: v for k, v in row.items() if k.startswith("config/")}
    return {k: v for k, v in row.items() if not k.startswith("config/")} | {"config": json.dumps(config,
                                                                                               sort_keys=True)}


def _final_score(rows: list[dict[str, Any]], trial: int) -> float:
    return float([r for r in rows if r["trial"] == trial][-1]["rank_score"])


def _plain_budget(budget: BenchmarkBudget) -> dict[str, Any]:
    return json.loads(json.dumps(dataclasses.asdict(budget)))


# -- the command line ----------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="gfm-env benchmark", description=__doc__.splitlines()[0])
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="smoke run (all steps, tiny budgets; under 2 minutes)")
    size.add_argument("--full", action="store_true", help="the headline run (the default)")
    parser.add_argument("--train-events", type=int, help="training events per SB3 run")
    parser.add_argument("--train-seeds", type=int, help="SB3 training seeds per algorithm")
    parser.add_argument("--random-lists", type=int, help=f"random-mode evaluation lists (>= {MIN_TASKS})")
    parser.add_argument("--trials", type=int, help="configurations every tuner's search draws")
    parser.add_argument("--search-events", type=int, help="training events of a configuration that survives "
                        "every round of the search")
    parser.add_argument("--fit-lists", type=int, help="training episodes the constants are fitted on")
    parser.add_argument("--algos", nargs="*", metavar="ALGO", help=f"SB3 algorithms, among {list(ALGOS)}")
    parser.add_argument("--tuners", nargs="*", metavar="TUNER", help="hand-written tuners")
    parser.add_argument("--scenarios", nargs="*", metavar="SCENARIO", help=f"among {list(SCENARIOS)}")
    executors.add_arguments(parser, jobs=DEFAULT_JOBS)
    parser.add_argument("--out", type=Path, default=Path("results/benchmark"))
    parser.add_argument("--force", action="store_true", help="redo every step")
    parser.add_argument("--report", action="store_true", help="only the tables and figures, from the result files")
    parser.add_argument("--readme", type=Path, help="also rewrite the generated block of this README")
    parser.add_argument("--add", nargs="+", metavar="TUNER", help="evaluate these tuners on the frozen lists of "
                        "--from beside its results: 'module:Class' or an SB3 zip ('[algo:]path.zip')")
    parser.add_argument("--from", dest="source", type=Path, default=Path("benchmarks/v3"),
                        help="the benchmark whose lists and rows --add compares against (default benchmarks/v3)")
    args = parser.parse_args(argv)
    require_positive(parser, args, "train_events", "train_seeds", "trials", "search_events", "fit_lists", "jobs")
    if args.random_lists is not None and args.random_lists < MIN_TASKS:
        parser.error(f"--random-lists must be an integer >= {MIN_TASKS} (the bootstrap resamples lists), "
                     f"got {args.random_lists}")
    for flag, given, known in (("--algos", args.algos, ALGOS), ("--scenarios", args.scenarios, SCENARIOS)):
        if given is not None and (not given or set(given) - set(known)):
            parser.error(f"{flag} takes names among {list(known)}, got {given}")
    if args.tuners is not None:
        from gfm_env.experiments.tuners import TUNERS

        if set(args.tuners) - set(TUNERS):
            parser.error(f"--tuners takes names among {sorted(TUNERS)}, got {args.tuners}")
    check_out(parser, args.out)
    if args.readme is not None and not args.readme.is_file():
        parser.error(f"--readme must be an existing README with the generated block, got {args.readme}")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    if args.add:
        from gfm_env.experiments.byo import run_added

        with locked(parser, args.out):
            try:
                run_added(args.add, args.source, args.out, jobs=args.jobs)
            except (ValueError, ProvenanceError) as err:
                parser.error(f"--add: {err}")
        print((args.out / "benchmark.md").read_text())
        return
    if not args.report:
        budget = QUICK if args.quick else FULL
        search = budget.search
        if args.trials or args.search_events:
            search = dataclasses.replace(search, trials=args.trials or search.trials,
                                         events=args.search_events or search.events)
        changes: dict[str, Any] = {k: getattr(args, k) for k in ("train_events", "train_seeds", "random_lists",
                                                                 "fit_lists") if getattr(args, k)}
        for k in ("algos", "tuners", "scenarios"):
            if getattr(args, k) is not None:
                changes[k] = tuple(getattr(args, k))
        try:
            budget = dataclasses.replace(budget, search=search, **changes)
        except ValueError as err:
            parser.error(str(err))
        with locked(parser, args.out), executors.from_args(parser, args) as executor:
            Benchmark(args.out, budget, force=args.force, executor=executor).run()
    else:
        if not args.out.is_dir():
            parser.error(f"--out: {args.out} holds no benchmark to report on (run gfm-env benchmark first)")
        try:
            rebuild_report(args.out)
        except (ProvenanceError, KeyError, TypeError, ValueError) as err:
            parser.error(f"--out: {err}")
    if args.readme:
        from gfm_env.experiments.benchmark_report import write_readme

        try:
            write_readme(args.out, args.readme)
        except ValueError as err:
            parser.error(f"--readme: {err}")
    print((args.out / "benchmark.md").read_text())


__all__ = ["SCENARIOS", "BenchmarkBudget", "Benchmark", "Entry", "QUICK", "FULL", "scenario_config", "list_seeds",
           "reach", "stable_in_reach", "evaluate_roster", "main"]
