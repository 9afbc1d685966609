"""Benchmark v3: does anything beat a well-chosen constant? Relay ESC, its variants, Bayesian
optimisation and SB3 policies, with equal priors, against the baselines a reviewer asks for.

Protocol (``gfm-env benchmark``, a :class:`~gfm_env.experiments.study.Study`: every step
stamped and resumable; the v3 env rules, so no progress clock in the observation):

1. **Lists** (``lists.csv``): the evaluation episodes. Per paper case one list (the case's
   event is the paper's repeatable pulse, so every seed gives the same list: identical
   lists are one task); in random mode ``random_lists`` lists seeded from
   :data:`EVAL_SEED0` (>= 30 in the full run). Training (seeds from 0), SB3's own
   evaluation (10,000) and the search's validation (20,000) never see them.
2. **Constants** (``train_costs.csv``, ``constants.csv``, ``constants_fit.csv``): fitted on
   the first episodes of ``fit_lists`` training lanes (the stream the SB3 runs train on), at
   least as many events as every tuner's search spends. The *tuned constant* (the gain with
   the lowest total J on them: the grid gains around the minimum, refined by a parabola,
   :func:`fit_on_grid`), the *per-topology constant* (the same per topology; the policy sees
   the topology), each with a bootstrap over the training episodes (the interval of the
   fitted gain and of its mean J) and how many episodes the fit needs to settle; and the
   *reach*: the central 90 % of the first :data:`REACH_LISTS` episodes' events' own best
   gains, the gains a causal tuner, which sees an event only after it has chosen, could be
   led to play.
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
    gfm-env benchmark --full --out benchmarks/v3 --plan   # what a resume would reuse and redo, and why
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gfm_env import executor as executors
from gfm_env.env import PlannedEvent
from gfm_env.evaluate import unstable_cost
from gfm_env.executor import Executor
from gfm_env.experiments.fits import FIT_REPS, bootstrap_fit, fitted_gain, settling, settling_sizes
from gfm_env.experiments.flags import check_out, locked, require_positive
from gfm_env.experiments.oracle import CostTable, event_hash
from gfm_env.experiments.protocol import (
    ALGOS,
    BASELINE,
    DEFAULT_JOBS,
    EVAL_SEED0,
    FIT_MARGIN,
    FIT_SEED,
    FIT_SEED0,
    FULL,
    QUICK,
    REACH_LISTS,
    REACH_QUANTILES,
    SCENARIOS,
    TRAIN_ID,
    BenchmarkBudget,
    Entry,
    budget_of,
    evaluate_roster,
    evaluation_lists,
    fit_plans,
    list_seeds,
    plain_budget,
    reach,
    scenario_config,
    stable_in_reach,
)
from gfm_env.experiments.statistics import MIN_TASKS
from gfm_env.experiments.study import Step, Study, sealed_as
from gfm_env.paper import MP_RANGE
from gfm_env.provenance import ProvenanceError, content_hash
from gfm_env.results import read_csv, read_frame

logger = logging.getLogger(__name__)
#: The README's generated block.
README_BEGIN = "<!-- benchmark:begin (generated by gfm-env benchmark --report --readme README.md) -->"
README_END = "<!-- benchmark:end -->"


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
        return {"budget": plain_budget(self.budget), "train_id": TRAIN_ID}

    def steps(self) -> list[Step]:
        b = self.budget
        sizes = {"n_events": b.n_events, "scenarios": list(b.scenarios), "random_lists": b.random_lists}
        return [
            Step("lists", ("lists.csv",), self.write_lists, lambda: {**sizes, "lists": self.lists_hash()}),
            Step("constants", ("train_costs.csv", "train_best.csv", "constants.csv", "constants_fit.csv"),
                 self.fit_constants,
                 lambda: {"fit_lists": b.fit_lists, "n_events": b.n_events, "scoring": self._scoring(),
                          "reach_quantiles": list(REACH_QUANTILES), "reach_lists": REACH_LISTS,
                          "fit_margin": FIT_MARGIN, "bootstrap": [FIT_REPS, FIT_SEED]}),
            Step("oracle", ("oracle.csv", "static_oracle.csv"), self.oracle, lambda: {"scoring": self._scoring()},
                 reads=("lists.csv", "constants.csv")),
            Step("search", ("search.csv", "tuned.json", *(f"tuned_{a}.yml" for a in b.algos)), self.search,
                 lambda: {"search": dataclasses.asdict(b.search), "tuners": list(b.tuners), "algos": list(b.algos),
                          "val_lists": b.val_lists, "n_events": b.n_events, "hyperparams": b.hyperparams,
                          "train_id": TRAIN_ID}),
            Step("search check", ("search_check.csv",), self.check_search,
                 lambda: {"search": dataclasses.asdict(b.search), "val_lists": b.val_lists, "n_events": b.n_events,
                          "hyperparams": b.hyperparams, "fresh_validation": FRESH_VALIDATION},
                 reads=("search.csv",)),
            Step("training", ("training.csv",), self.train,
                 lambda: {"train_events": b.train_events, "train_seeds": b.train_seeds,
                          "checkpoint_every": b.checkpoint_every, "hyperparams": b.hyperparams}, reads=("tuned.json",),
                 intact=self.runs_intact),
            Step("evaluation", ("traces.csv",), self.evaluate, lambda: {"n_events": b.n_events},
                 reads=("lists.csv", "constants.csv", "tuned.json", "training.csv")),
            Step("episodes", ("episodes.csv", "case_traces.csv"), self.episodes, dict,
                 reads=("traces.csv", "oracle.csv", "static_oracle.csv")),
            Step("report", ("summary.csv", "learning_curve.csv", "learning_curve.png", "benchmark_droop_cost.png"),
                 self.report, dict, reads=("episodes.csv", "case_traces.csv")),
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
        lists = fit_plans(self.budget)
        events = [e for plan in lists for e in plan]
        grid = table.grid()
        # The reach, and where the fits start: the first REACH_LISTS episodes at every grid gain.
        head = [e for plan in lists[:REACH_LISTS] for e in plan]
        J = table.cost((e, mp) for e in head for mp in grid).reshape(len(head), len(grid))
        penalty = unstable_cost(cfg.cost.weights)
        stable = J.min(axis=1) < penalty
        best = grid[np.argmin(J[stable], axis=1)]
        self.write_csv("train_best.csv", [{"mp": float(g), "events": int(np.sum(best == g))} for g in grid]
                       + [{"mp": "unstable_everywhere", "events": int((~stable).sum())}])
        low, high = (float(np.quantile(best, q, method="lower" if q < 0.5 else "higher")) for q in REACH_QUANTILES)
        def start(rows: np.ndarray) -> tuple[int, int]:  # the bracket around the head's own minimum
            k = int(np.argmin(rows.sum(axis=0))) if len(rows) else len(grid) // 2
            return max(0, k - FIT_MARGIN), min(len(grid) - 1, k + FIT_MARGIN)

        by_topology = {t: [e for e in events if e.topology == t] for t in sorted({e.topology for e in events})}
        fits = {"all": fit_on_grid(table, events, grid, start(J))}
        fits.update({t: fit_on_grid(table, evs, grid, start(J[[e.topology == t for e in head]]))
                     for t, evs in by_topology.items()})
        table.save()
        rows = lane_sums(table, lists)
        self.write_csv("train_costs.csv", rows)
        out, fit_rows = [], []
        for topology, (mp, J_total) in fits.items():
            name = BASELINE if topology == "all" else "topology_constant"
            n = len(events) if topology == "all" else len(by_topology[topology])
            gains, per_lane, counts = lane_table(rows, topology)
            on_grid = np.isclose(gains[:, None], grid[None, :], rtol=0.0, atol=1e-12).any(axis=1)
            interval = bootstrap_fit(gains, per_lane, counts, mp, seed=FIT_SEED, fit_on=on_grid)
            out.append({"name": name, "topology": topology, "mp": mp, **{k: interval[k] for k in
                        ("mp_ci_low", "mp_ci_high")}, "J_total": J_total, "J_mean": J_total / n,
                        **{k: interval[k] for k in ("J_mean_ci_low", "J_mean_ci_high")}, "n_events": n,
                        "n_lanes": len(lists), "quantile": ""})
            fit_rows += [{"name": name, "topology": topology, **r} for r in
                         settling(gains, per_lane, counts, mp, settling_sizes(len(lists)), seed=FIT_SEED,
                                  fit_on=on_grid)]
        out += [{"name": name, "topology": "all", "mp": mp, "n_events": len(best), "n_lanes": REACH_LISTS,
                 "quantile": q} for name, mp, q in (("reach_low", low, REACH_QUANTILES[0]),
                                                    ("reach_high", high, REACH_QUANTILES[1]))]
        self.write_csv("constants.csv", out)
        self.write_csv("constants_fit.csv", fit_rows)
        logger.info("constants: tuned %.5f [%.5f, %.5f], per topology %s, reach [%.5f, %.5f] (%d simulations)",
                    fits["all"][0], out[0]["mp_ci_low"], out[0]["mp_ci_high"],
                    {t: round(f[0], 5) for t, f in fits.items() if t != "all"}, low, high, table.n_simulated)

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
                                              wrap=lambda a, name=name: (a, name, TRAIN_ID, b.n_events, {},
                                                                         self.search_block()))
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

    def search_block(self) -> int:
        """Training episodes a hand-written tuner's replicate is scored on in the search."""
        return max(1, -(-self.budget.search.events // self.budget.n_events))

    # -- 4b. the search, checked on fresh training events ------------------------------------------------
    def check_search(self) -> None:
        """search_check.csv: each tuner's two finalists (the best two of the last round that ranked
        two or more) scored again on training events the search never used: a hand-written
        tuner on the next blocks of training episodes, an SB3 configuration trained afresh on
        other seeds and scored on other validation episodes, with the search's replicates and
        that round's events. Does the ranking hold?"""
        from gfm_env.executor import mapper
        from gfm_env.experiments.tune import VAL_SEED0, rl_round_task
        from gfm_env.experiments.tuners import training_cost

        b, search = self.budget, self.budget.search
        trials = read_frame(self.path("search.csv"))
        tasks, index = [], []
        for name in (*b.tuners, *b.algos):
            mine = trials[trials["tuner"] == name]
            # The last round that ranked two or more (a search of few trials ends with one survivor).
            ranked = max((r for r, n in mine.groupby("rung").size().items() if n >= 2), default=search.rungs)
            finalists = mine[mine["rung"] == ranked].sort_values(["rank_score", "trial"], kind="stable").head(2)
            events = search.rung_events()[ranked - 1]
            for rank, row in enumerate(finalists.itertuples(index=False), start=1):
                config = json.loads(row.config)
                for r in range(search.seeds):
                    if name in b.tuners:  # the blocks after the search's own
                        block = self.search_block()
                        tasks.append((training_cost, (name, config, (search.seeds + r) * block,
                                                      max(1, -(-events // b.n_events)), TRAIN_ID, b.n_events, {})))
                    else:
                        tasks.append((rl_round_task, ((int(row.trial), config, 0, events, r), name, TRAIN_ID,
                                                      dict(b.hyperparams.get(name, {})),
                                                      str(self.out / "search_check" / name),
                                                      search.seed + search.seeds, b.val_lists, 30,
                                                      VAL_SEED0 + FRESH_VALIDATION)))
                    index.append((name, int(row.trial), rank, float(row.rank_score), r))
        scores = mapper(self.executor)(_call, tasks)
        rows: dict[tuple[str, int], dict[str, Any]] = {}
        for (name, trial, rank, score, r), fresh in zip(index, scores):
            row = rows.setdefault((name, trial), {"tuner": name, "trial": trial, "search_rank": rank,
                                                  "search_score": score})
            row[f"fresh_{r}"] = float(fresh)
        out = list(rows.values())
        for row in out:
            row["fresh_score"] = float(np.mean([row[f"fresh_{r}"] for r in range(search.seeds)]))
        for name in {r["tuner"] for r in out}:
            pair = sorted((r for r in out if r["tuner"] == name), key=lambda r: r["search_rank"])
            holds = len(pair) < 2 or pair[0]["fresh_score"] <= pair[1]["fresh_score"]
            for r in pair:
                r["holds"] = bool(holds)
        self.write_csv("search_check.csv", out)
        logger.info("search check: the ranking holds for %s of %d tuners",
                    sum(r["holds"] for r in out if r["search_rank"] == 1), len({r["tuner"] for r in out}))

    # -- 5. training -----------------------------------------------------------------------------------
    def run_dirs(self) -> list[tuple[str, int, Path]]:
        return [(algo, seed, self.out / "rl" / f"{algo}_s{seed}") for algo in self.budget.algos
                for seed in range(self.budget.train_seeds)]

    def runs_intact(self) -> bool:
        """Whether every run's final model and checkpoints are the files training.csv records."""
        rows = read_csv(self.path("training.csv"))
        if len(rows) != len(self.run_dirs()):
            return False
        for row, (_, _, path) in zip(rows, self.run_dirs()):
            if not sealed_as(path / "final.zip", row["final_sha256"]):
                return False
            for events, sha in json.loads(row["checkpoints"]):
                if not any(sealed_as(p, sha) for p in (path / "checkpoints").glob(f"*_{events}_steps.zip")):
                    return False
        return True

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

        constants = read_frame(self.path("constants.csv"))
        mp_tc = float(constants.loc[constants["name"] == BASELINE, "mp"].iloc[0])
        per_topology = {str(t): float(mp) for t, mp in constants.loc[constants["name"] == "topology_constant",
                                                                        ["topology", "mp"]].itertuples(index=False)}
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


#: Offset of the search check's validation episodes from the search's own (tune.VAL_SEED0).
FRESH_VALIDATION = 1_000


def _call(task: tuple) -> Any:
    """``fn(arg)`` of a ``(fn, arg)`` task (an executor runs one kind of function per map)."""
    fn, arg = task
    return fn(arg)


def fit_on_grid(table: CostTable, events: Sequence[PlannedEvent], grid: np.ndarray,
                start: tuple[int, int]) -> tuple[float, float]:
    """The fixed gain with the lowest total J over ``events``, and that total.

    The grid gains ``grid[start[0]:start[1] + 1]`` are evaluated on every event, and the
    bracket widens, one grid point at a time, until its lowest total sits
    :data:`FIT_MARGIN` points inside it (or at an end of the grid). The gain is the vertex
    of the parabola through the lowest point and its neighbours
    (:func:`~gfm_env.experiments.fits.fitted_gain`), evaluated on every event for its total.
    The bootstrap (:func:`~gfm_env.experiments.fits.bootstrap_fit`) re-fits each resample
    with the same rule on the same grid gains, so its interval is this estimator's.
    """
    lo, hi = start
    while True:
        gains = grid[lo:hi + 1]
        totals = table.cost((e, mp) for e in events for mp in gains).reshape(len(events), len(gains)).sum(axis=0)
        k = lo + int(np.argmin(totals))
        if k - lo < FIT_MARGIN and lo > 0:
            lo -= 1
        elif hi - k < FIT_MARGIN and hi < len(grid) - 1:
            hi += 1
        else:
            break
    mp = float(fitted_gain(gains, totals))
    return mp, float(table.cost((e, mp) for e in events).sum())


def lane_sums(table: CostTable, lists: list[list[PlannedEvent]]) -> list[dict[str, Any]]:
    """train_costs.csv's rows: per training episode (lane) and topology, the events' total J
    at every gain the fits evaluated on all of them (the bracket of grid gains around each fit's
    minimum and the fitted gains), the unit the fits' bootstrap resamples."""
    rows = []
    for seed, plan in zip(range(FIT_SEED0, FIT_SEED0 + len(lists)), lists):
        for topology in sorted({e.topology for e in plan}):
            evals = [table.evals[event_hash(e)] for e in plan if e.topology == topology]
            gains = sorted(set.intersection(*(set(v) for v in evals)))
            rows.append({"list_seed": seed, "topology": topology, "n_events": len(evals),
                         **{f"J@{mp!r}": float(sum(v[mp] for v in evals)) for mp in gains}})
    columns = sorted({k for r in rows for k in r if k.startswith("J@")}, key=lambda k: float(k[2:]))
    return [{**{k: r[k] for k in ("list_seed", "topology", "n_events")}, **{k: r.get(k, "") for k in columns}}
            for r in rows]


def lane_table(rows: list[dict[str, Any]], topology: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """From train_costs.csv's rows: the gains known for every episode's events of ``topology``
    (``"all"``: all of them), each episode's total J there (L, G) and its event count (L,)."""
    seeds = sorted({int(r["list_seed"]) for r in rows})
    mine = [r for r in rows if topology in ("all", r["topology"])]
    gains = sorted(float(k[2:]) for k in rows[0] if k.startswith("J@")
                   and all(r[k] not in ("", None) and r[k] == r[k] for r in mine))
    index = {s: i for i, s in enumerate(seeds)}
    per_lane, counts = np.zeros((len(seeds), len(gains))), np.zeros(len(seeds))
    for r in mine:
        i = index[int(r["list_seed"])]
        per_lane[i] += [float(r[f"J@{g!r}"]) for g in gains]
        counts[i] += int(r["n_events"])
    return np.array(gains), per_lane, counts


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


def _flat_config(row: dict[str, Any]) -> dict[str, Any]:
    config = {k.split("/", 1)[1]: v for k, v in row.items() if k.startswith("config/")}
    return {k: v for k, v in row.items() if not k.startswith("config/")} | {"config": json.dumps(config,
                                                                                               sort_keys=True)}


def _final_score(rows: list[dict[str, Any]], trial: int) -> float:
    return float([r for r in rows if r["trial"] == trial][-1]["rank_score"])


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
    parser.add_argument("--plan", action="store_true", help="say what a run with these flags would reuse of --out "
                        "and what it would redo, and why; run nothing")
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
        if args.plan:
            for name, what in Benchmark(args.out, budget, force=args.force).plan():
                print(f"{name}: {what}")
            return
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


__all__ = ["SCENARIOS", "TRAIN_ID", "EVAL_SEED0", "BenchmarkBudget", "Benchmark", "Entry", "QUICK", "FULL",
           "scenario_config", "list_seeds", "evaluation_lists", "reach", "stable_in_reach", "evaluate_roster",
           "budget_of", "rebuild_report", "main"]
