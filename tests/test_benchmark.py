"""Benchmark v3 end to end on its quick budget: files, baselines, equal priors, statistics,
provenance, safe resume, a tuner of one's own, and the README block rebuilt from tracked files.

``gfm-env benchmark --quick`` runs every step of the headline run on tiny budgets (2
search configurations, 2 SB3 algorithms x 2 seeds x 96 events, 12-event lists); it must
stay under 2 minutes on the 2-core machine.
"""

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gfm_env.experiments.benchmark import QUICK, reach, stable_in_reach
from gfm_env.experiments.benchmark_report import README_BEGIN, README_END, write_markdown, write_readme, write_report
from gfm_env.provenance import make_stamp, seal, status

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "gfm_env.experiments.cli", "benchmark"]
TRACKED = ROOT / "benchmarks" / "v3"
FILES = ("lists.csv", "train_costs.csv", "train_best.csv", "constants.csv", "constants_fit.csv", "oracle.csv",
         "static_oracle.csv", "search.csv", "search_check.csv", "tuned.json", "training.csv", "traces.csv",
         "episodes.csv", "case_traces.csv", "summary.csv", "learning_curve.csv", "learning_curve.png",
         "benchmark_droop_cost.png", "run.json", "benchmark.md")


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("benchmark")
    subprocess.run([*CLI, "--quick", "--out", str(out)], cwd=ROOT, check=True, capture_output=True, timeout=900)
    return out


def test_every_file_is_stamped_and_every_baseline_and_tuner_has_its_rows(quick):
    for name in FILES:
        assert status(quick / name) == "ok", name
    episodes = rows(quick / "episodes.csv")
    agents = {r["agent"] for r in episodes}
    assert {"midpoint", "tuned_constant", "topology_constant", "static_oracle", "event_oracle"} <= agents
    for tuner in QUICK.tuners:
        assert {tuner, f"{tuner}_tuned"} <= agents
    for algo in QUICK.algos:
        mine = [r for r in episodes if r["agent"] == algo]
        assert {r["train_seed"] for r in mine} == {"0", "1"}
        assert "0" in {r["train_events"] for r in mine if r["final"] == "False"}  # the untrained policy
        assert any(r["final"] == "True" for r in mine)
    lists = rows(quick / "lists.csv")
    for scenario in QUICK.scenarios:
        seeds = {r["list_seed"] for r in lists if r["scenario"] == scenario}
        assert len(seeds) == (1 if scenario.startswith("case") else QUICK.random_lists)  # identical lists: one task
    summary = rows(quick / "summary.csv")
    rl = [r for r in summary if r["row"] == "ppo" and r["metric"] == "vs_tuned_constant"]
    assert len(rl) == len(QUICK.scenarios) and all(r["n_runs"] == "2" for r in rl)
    random = [r for r in summary if r["scenario"] == "random" and r["metric"] == "vs_tuned_constant"]
    assert all(float(r["ci_low"]) <= float(r["iqm"]) <= float(r["ci_high"]) for r in random)
    # deterministic tuners get intervals from the bootstrap over lists
    esc = next(r for r in random if r["row"] == "relay_esc")
    assert esc["n_runs"] == "1" and esc["n_tasks"] == str(QUICK.random_lists) and esc["has_interval"] == "True"
    case = next(r for r in summary if r["row"] == "relay_esc" and r["scenario"] == "case1"
                and r["metric"] == "vs_tuned_constant")
    assert case["has_interval"] == "False"  # one run on one list: one number, no interval


def test_regrets_are_consistent_with_their_definitions(quick):
    episodes = rows(quick / "episodes.csv")
    assert all(float(r["dynamic_regret"]) >= -1e-9 for r in episodes)  # J* is the best J known for each event
    assert all(float(r["vs_tuned_constant"]) == 0.0 for r in episodes if r["agent"] == "tuned_constant")
    by = {(r["agent"], r["scenario"], r["list_seed"]): float(r["J_total"]) for r in episodes if r["train_seed"] == "-1"}
    for (agent, scenario, seed), total in by.items():
        if agent == "static_oracle":  # the best constant in hindsight is no worse than the fitted one
            assert total <= by[("tuned_constant", scenario, seed)] + 1e-3
            assert by[("event_oracle", scenario, seed)] <= total + 1e-3
    for r in episodes:  # the avoidable sums leave out exactly the unavoidable events
        if r["agent"] not in ("static_oracle",):
            assert float(r["J_avoidable"]) <= float(r["J_total"]) + 1e-9


def test_every_tuner_is_searched_with_the_same_budget(quick):
    search = rows(quick / "search.csv")
    tuned = json.loads((quick / "tuned.json").read_text())
    names = (*QUICK.tuners, *QUICK.algos)
    assert set(tuned["tuned"]) == set(names)
    plans = {}
    for name in names:
        mine = [r for r in search if r["tuner"] == name]
        plans[name] = sorted((int(r["rung"]), int(r["events"])) for r in mine)
        assert len({r["trial"] for r in mine}) == QUICK.search.trials
        config = json.loads(next(r["config"] for r in mine if int(r["trial"]) == tuned["tuned"][name]["trial"]))
        assert config == tuned["tuned"][name]["config"]
    assert len({tuple(p) for p in plans.values()}) == 1  # the same rounds and events for every tuner
    assert tuned["events_per_tuner"] == QUICK.search.total_events()
    ppo = {json.loads(r["config"])["gamma"] for r in search if r["tuner"] == "ppo"}
    assert ppo <= {0.0, 0.5, 0.9, 0.99}  # gamma is searched, 0 among its values


def test_reach_is_the_central_share_of_the_training_optima_and_marks_events(quick):
    low, high = reach(quick / "constants.csv")
    hist = [r for r in rows(quick / "train_best.csv") if r["mp"] != "unstable_everywhere"]
    best = np.repeat([float(r["mp"]) for r in hist], [int(r["events"]) for r in hist])
    assert low == np.quantile(best, 0.05, method="lower") and high == np.quantile(best, 0.95, method="higher")
    evals = {0.003: 50.0, 0.004: 1092.0, 0.01: 1092.0, 0.02: 1092.0}  # stable only at the range's bottom
    assert not stable_in_reach(evals, 0.005, 0.015, 1092.0)  # unstable at every gain in reach: unavoidable
    assert stable_in_reach(evals, 0.003, 0.015, 1092.0)
    assert stable_in_reach({0.01: 20.0, 0.02: 30.0}, 0.005, 0.015, 1092.0)
    assert not stable_in_reach({0.003: 20.0, 0.02: 1092.0}, 0.0195, 0.0196, 1092.0)  # judged at the nearest gain


def test_the_constants_get_every_tuners_budget_and_carry_their_fits_interval(quick):
    """The constants are fitted on at least the training events a tuner's search spends; each
    fit's gain and training score come with a bootstrap interval over training episodes, and
    the per-episode table re-derives the fitted gain."""
    from gfm_env.experiments.benchmark import lane_table

    constants = {(r["name"], r["topology"]): r for r in rows(quick / "constants.csv")}
    tuned = json.loads((quick / "tuned.json").read_text())
    tc = constants[("tuned_constant", "all")]
    assert int(tc["n_events"]) >= tuned["events_per_tuner"] and int(tc["n_lanes"]) == QUICK.fit_lists
    costs = rows(quick / "train_costs.csv")
    for (name, topology), r in constants.items():
        if name not in ("tuned_constant", "topology_constant"):
            continue
        assert float(r["mp_ci_low"]) <= float(r["mp"]) <= float(r["mp_ci_high"])
        assert float(r["J_mean_ci_low"]) <= float(r["J_mean"]) <= float(r["J_mean_ci_high"])
        gains, per_lane, counts = lane_table(costs, topology)
        at = int(np.flatnonzero(gains == float(r["mp"]))[0])  # the fitted gain was evaluated on every event
        assert per_lane.sum(axis=0)[at] == pytest.approx(float(r["J_total"]), rel=1e-12)
        assert float(r["J_total"]) <= per_lane.sum(axis=0).min() * (1 + 0.02)  # and it is (nearly) the lowest seen
        assert counts.sum() == int(r["n_events"])
    fits = [r for r in rows(quick / "constants_fit.csv") if r["name"] == "tuned_constant"]
    assert int(fits[-1]["n_lanes"]) == QUICK.fit_lists
    assert float(fits[-1]["mp_ci_low"]) == pytest.approx(float(tc["mp_ci_low"]))


def test_the_search_is_checked_on_fresh_training_events(quick):
    check = rows(quick / "search_check.csv")
    for name in (*QUICK.tuners, *QUICK.algos):
        mine = sorted((r for r in check if r["tuner"] == name), key=lambda r: int(r["search_rank"]))
        assert [int(r["search_rank"]) for r in mine] == [1, 2]
        fresh = [float(r["fresh_score"]) for r in mine]
        assert all(r["holds"] == str(fresh[0] <= fresh[1]) for r in mine)
        assert all(float(r["fresh_score"]) == pytest.approx(np.mean([float(r[f"fresh_{k}"])
                                                                     for k in range(QUICK.search.seeds)]))
                   for r in mine)


def test_a_rerun_reuses_everything_and_a_damaged_file_is_caught(quick):
    finals = {p: p.stat().st_mtime_ns for p in quick.glob("rl/*/final.zip")}
    traces = (quick / "traces.csv").stat().st_mtime_ns
    summary = (quick / "summary.csv").read_text()
    subprocess.run([*CLI, "--quick", "--out", str(quick)], cwd=ROOT, check=True, capture_output=True, timeout=900)
    assert {p: p.stat().st_mtime_ns for p in finals} == finals  # no run retrained
    assert (quick / "traces.csv").stat().st_mtime_ns == traces  # nor re-evaluated
    assert (quick / "summary.csv").read_text() == summary  # same statistics (seeded bootstrap)
    record = json.loads((quick / "run.json").read_text())
    assert len(record["invocations"]) == 2 and record["wall_time_s"] == pytest.approx(
        sum(i["wall_time_s"] for i in record["invocations"]), abs=0.2)
    assert all(v == "reused" for v in record["invocations"][1]["steps_s"].values())

    text = (quick / "episodes.csv").read_text()
    (quick / "episodes.csv").write_text(text[: len(text) // 2])  # truncated mid-row
    report = subprocess.run([*CLI, "--report", "--out", str(quick)], cwd=ROOT, capture_output=True, text=True,
                            timeout=300)
    assert report.returncode == 2 and "episodes.csv is truncated or corrupted" in report.stderr
    (quick / "run.json").write_bytes(b"\xff\xfe garbled")
    subprocess.run([*CLI, "--quick", "--out", str(quick)], cwd=ROOT, check=True, capture_output=True, timeout=900)
    assert status(quick / "episodes.csv") == "ok" and (quick / "summary.csv").read_text() == summary
    assert (quick / "run.json.damaged").exists() and status(quick / "run.json") == "ok"  # named, set aside, redone


def test_a_v2_results_folder_is_never_read_as_v3(quick, tmp_path):
    """A file stamped by the v2 benchmark (kind "oracle") does not pass for a v3 step's."""
    from gfm_env.experiments.benchmark import Benchmark

    shutil.copy(quick / "lists.csv", tmp_path / "lists.csv")
    seal(tmp_path / "lists.csv", make_stamp("oracle", budget={}, event_lists="x"))
    bench = Benchmark(tmp_path, QUICK)
    step = next(s for s in bench.steps() if s.name == "lists")
    assert status(tmp_path / "lists.csv", bench.stamp(step)) == "stale"


def test_readme_block_is_the_markdown_byte_for_byte(quick, tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{README_BEGIN}\nold table\n{README_END}\nrest\n")
    write_readme(quick, readme)
    text = readme.read_text()
    assert text == f"intro\n{README_BEGIN}\n{(quick / 'benchmark.md').read_text()}{README_END}\nrest\n"
    assert "tuned constant" in text and "PPO (2 seeds x 96 events)" in text and "per-event oracle" in text
    readme.write_text("no markers\n")
    with pytest.raises(ValueError, match="no generated block"):
        write_readme(quick, readme)


def test_a_tuner_of_ones_own_gets_rows_on_the_frozen_lists(quick, tmp_path):
    out = tmp_path / "mine"
    model = next(quick.glob("rl/ppo_s0/final.zip"))
    res = subprocess.run([*CLI, "--add", "agents.esc:AdaptiveRelayESC", f"ppo:{model}", "--from", str(quick),
                          "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    episodes = rows(out / "episodes.csv")
    added = [r for r in episodes if r["agent"].startswith("added:")]
    assert {r["agent"] for r in added} == {"added:AdaptiveRelayESC", "added:final"}
    # the added adaptive relay is the cold one: the same numbers as the benchmark's own cold row
    mine = {(r["scenario"], r["list_seed"]): r["J_total"] for r in added if r["agent"] == "added:AdaptiveRelayESC"}
    theirs = {(r["scenario"], r["list_seed"]): r["J_total"] for r in episodes if r["agent"] == "adaptive_relay_esc"}
    assert mine == theirs
    assert "AdaptiveRelayESC (added)" in (out / "benchmark.md").read_text()
    assert not (out / "traces.csv").exists() and not (out / "rl").exists()  # nothing else was re-run


@pytest.mark.parametrize("args, flag", [
    (["--train-events", "0"], "--train-events"), (["--jobs", "0"], "--jobs"), (["--quick", "--full"], "--full"),
    (["--random-lists", "1"], "--random-lists"), (["--trials", "0"], "--trials"), (["--tuners", "nosuch"], "--tuners"),
    (["--algos", "dqn"], "--algos"), (["--scenarios", "case9"], "--scenarios"), (["--search-events", "0"],
                                                                                 "--search-events"),
    (["--add", "nosuch.module:Thing"], "--add"), (["--add", "agents.esc:Nothing"], "--add"),
    (["--add", "missing.zip"], "--add"), (["--report"], "--out"), (["--fit-lists", "0"], "--fit-lists")])
def test_bad_flags_name_themselves(args, flag, tmp_path):
    res = subprocess.run([*CLI, *args, "--out", str(tmp_path / "none")], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2 and flag in res.stderr and "Traceback" not in res.stderr, (args, res.stderr)


def test_the_tracked_results_rebuild_the_readme_block_byte_for_byte(tmp_path):
    """The headline's files are tracked in benchmarks/v3 with their stamps; the report and
    the README block are rebuilt from them alone (no simulation), and equal the README's."""
    for path in TRACKED.iterdir():
        if path.is_file():
            shutil.copy(path, tmp_path / path.name)
    for name in ("episodes.csv", "case_traces.csv", "constants.csv", "constants_fit.csv", "oracle.csv", "tuned.json",
                 "search_check.csv", "training.csv", "run.json"):
        assert status(tmp_path / name) == "ok", name
    write_report(tmp_path)
    (tmp_path / "summary.csv.stamp.json").unlink()  # rebuilt: sealed afresh, as the report step does
    seal(tmp_path / "summary.csv", make_stamp("rebuilt", code=()))
    assert (tmp_path / "summary.csv").read_text() == (TRACKED / "summary.csv").read_text()
    write_markdown(tmp_path)
    readme = (ROOT / "README.md").read_text()
    block = readme.split(README_BEGIN + "\n", 1)[1].split(README_END, 1)[0]
    assert block == (tmp_path / "benchmark.md").read_text() == (TRACKED / "benchmark.md").read_text()


def test_the_wall_time_counts_the_invocations_behind_the_results_as_they_stand():
    """A run every step of which a later one redid is superseded; an interrupted invocation
    whose finished steps a rerun reused still counts."""
    from gfm_env.experiments.benchmark_report import standing_invocations, step_times

    old = {"wall_time_s": 60.0, "steps_s": {"lists": 1.0, "search": 50.0}}
    cut = {"wall_time_s": 20.0, "steps_s": {"lists": 1.0, "search": 15.0}, "interrupted": "search"}
    rest = {"wall_time_s": 70.0, "steps_s": {"lists": "reused", "search": 60.0}}
    standing, superseded = standing_invocations([old, cut, rest])
    assert superseded == [old] and standing == [cut, rest]
    assert step_times(standing) == {"lists": 1.0, "search": 75.0}
    assert standing_invocations([old, rest]) == ([old, rest], [])  # lists of the old run still stands
