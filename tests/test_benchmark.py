"""The benchmark's quick run end to end: files, statistics, provenance, safe resume, README block.

``gfm-env benchmark --quick`` is the smoke version of the headline run (2 training seeds
x 96 events per algorithm, 2 lists of 12 events per scenario); it must stay under 3
minutes on the 2-core machine.
"""

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from gfm_env.experiments.benchmark import README_BEGIN, README_END, write_readme
from gfm_env.provenance import status

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "gfm_env.experiments.cli", "benchmark"]
ALGOS = ("ppo", "sac", "td3", "a2c")


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("benchmark")
    subprocess.run([*CLI, "--quick", "--out", str(out)], cwd=ROOT, check=True, capture_output=True, timeout=900)
    return out


def test_result_files_are_stamped_and_complete(quick):
    for name in ("oracle.csv", "static_oracle.csv", "traces.csv", "benchmark.csv", "benchmark_summary.csv",
                 "benchmark_improvement.csv", "learning_curve.csv", "run.json"):
        assert status(quick / name) == "ok", name
    for name in ("benchmark.md", "learning_curve.png", "benchmark_droop_cost.png"):
        assert (quick / name).stat().st_size > 0
    bench = rows(quick / "benchmark.csv")
    assert {"agent", "train_seed", "scenario", "list_seed", "dynamic_regret", "static_regret"} <= set(bench[0])
    for algo in ALGOS:
        assert {r["train_seed"] for r in bench if r["agent"] == algo} == {"0", "1"}
    summary = rows(quick / "benchmark_summary.csv")
    assert {"agent", "scenario", "metric", "iqm", "median", "ci_low", "ci_high", "n_runs"} <= set(summary[0])
    ppo = [r for r in summary if r["agent"] == "ppo" and r["metric"] == "dynamic_regret"]
    assert len(ppo) == 4 and all(r["n_runs"] == "2" and float(r["ci_low"]) <= float(r["iqm"]) <= float(r["ci_high"])
                                 for r in ppo)
    improvement = rows(quick / "benchmark_improvement.csv")
    assert {r["agent"] for r in improvement} >= set(ALGOS) and "relay_esc" not in {r["agent"] for r in improvement}
    curve = rows(quick / "learning_curve.csv")
    assert {int(r["train_events"]) for r in curve if r["agent"] == "ppo"} == {64}  # at rollout starts (32 events)


def test_dynamic_regret_is_never_negative(quick):
    """J* is the best cost known for each event, so no agent can beat it."""
    bench = rows(quick / "benchmark.csv")
    assert all(float(r["dynamic_regret"]) >= 0.0 for r in bench)
    assert any(float(r["dynamic_regret"]) > 0.0 for r in bench)


def test_a_rerun_reuses_everything_and_a_truncated_file_is_caught(quick):
    finals = {p: p.stat().st_mtime_ns for p in quick.glob("rl/*/final.zip")}
    traces = (quick / "traces.csv").stat().st_mtime_ns
    summary = (quick / "benchmark_summary.csv").read_text()
    subprocess.run([*CLI, "--quick", "--out", str(quick)], cwd=ROOT, check=True, capture_output=True, timeout=900)
    assert {p: p.stat().st_mtime_ns for p in finals} == finals  # no run retrained
    assert (quick / "traces.csv").stat().st_mtime_ns == traces  # nor re-evaluated
    assert (quick / "benchmark_summary.csv").read_text() == summary  # same statistics (seeded bootstrap)

    text = (quick / "traces.csv").read_text()
    (quick / "traces.csv").write_text(text[: len(text) // 2])  # truncated mid-row
    report = subprocess.run([*CLI, "--report", "--out", str(quick)], cwd=ROOT, capture_output=True, text=True,
                            timeout=300)
    assert report.returncode != 0 and "traces.csv is truncated or corrupted" in report.stderr
    subprocess.run([*CLI, "--quick", "--out", str(quick)], cwd=ROOT, check=True, capture_output=True, timeout=900)
    assert status(quick / "traces.csv") == "ok" and (quick / "benchmark_summary.csv").read_text() == summary


def test_readme_block_is_generated_from_the_results(quick, tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{README_BEGIN}\nold table\n{README_END}\nrest\n")
    write_readme(quick, readme)
    text = readme.read_text()
    assert "old table" not in text and text.startswith("intro\n") and text.endswith("rest\n")
    assert "| relay_esc |" in text and "PPO (2 seeds x 96 events)" in text and "Probability" in text
    readme.write_text("no markers\n")
    with pytest.raises(ValueError, match="no generated block"):
        write_readme(quick, readme)


def test_bad_flags_name_themselves():
    for args, flag in ((["--train-events", "0"], "--train-events"), (["--jobs", "0"], "--jobs"),
                       (["--quick", "--full"], "--full")):
        res = subprocess.run([*CLI, *args, "--out", "/nonexistent"], cwd=ROOT, capture_output=True, text=True,
                             timeout=120)
        assert res.returncode == 2 and flag in res.stderr, (args, res.stderr)
