"""The main job: the quick reproduction writes every file, and figures never re-simulate."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "gfm_env.experiments.cli"]
FILES = ("fig3_cost_vs_droop.png", "fig4_esc_tracking.png", "fig5_frequency_response.png",
         "benchmark/benchmark_droop_cost.png", "benchmark/benchmark.md", "benchmark/episodes.csv",
         "benchmark/learning_curve.png", "report.md", "sweep.csv", "esc_tracking.csv", "fig5.csv")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    subprocess.run([*CLI, "reproduce", "--quick", "--out", str(out)], cwd=ROOT,
                   check=True, capture_output=True, timeout=600)
    return out


def test_quick_reproduction_writes_every_file(quick_run):
    for name in FILES:
        assert (quick_run / name).stat().st_size > 0, name
    report = (quick_run / "report.md").read_text()
    assert "optimum S1" in report and "ESC band" in report and "Fig. 5" in report and "relay ESC, tuned" in report


def test_figures_and_report_read_results_only(quick_run, monkeypatch):
    import gfm_env.evaluate
    import gfm_env.simulator
    from gfm_env.experiments.reproduce import draw

    def forbidden(*args, **kwargs):
        raise AssertionError("a figure step simulated")

    monkeypatch.setattr(gfm_env.simulator, "simulate", forbidden)
    monkeypatch.setattr(gfm_env.evaluate, "simulate", forbidden)
    (quick_run / "report.md").unlink()
    draw(quick_run)
    assert (quick_run / "report.md").exists()


def test_an_interrupted_run_keeps_finished_steps(quick_run):
    before = (quick_run / "sweep.csv").stat().st_mtime_ns
    subprocess.run([*CLI, "reproduce", "--quick", "--out", str(quick_run)], cwd=ROOT,
                   check=True, capture_output=True, timeout=600)
    assert (quick_run / "sweep.csv").stat().st_mtime_ns == before  # present results are not recomputed


def test_a_full_run_after_a_quick_one_redoes_every_step(quick_run):
    """The quick run's files carry the quick budget's stamp, which the full run does not accept."""
    from gfm_env.experiments.benchmark import Benchmark
    from gfm_env.experiments.reproduce import FULL, QUICK, Reproduction
    from gfm_env.experiments.sweep import STEP
    from gfm_env.provenance import up_to_date

    assert FULL.sweep_step == STEP
    quick, full = Reproduction(quick_run, QUICK), Reproduction(quick_run, FULL)
    for q, f in zip(quick.steps(), full.steps()):
        if q.name == "sweep":
            assert up_to_date(quick_run / "sweep.csv", quick.stamp(q))
            assert not up_to_date(quick_run / "sweep.csv", full.stamp(f))
    bench = {s.name: s for s in Benchmark(quick_run / "benchmark", FULL.benchmark).steps()}
    quick_bench = Benchmark(quick_run / "benchmark", QUICK.benchmark)
    assert up_to_date(quick_run / "benchmark" / "constants.csv",
                      quick_bench.stamp({s.name: s for s in quick_bench.steps()}["constants"]))
    assert not up_to_date(quick_run / "benchmark" / "constants.csv",
                          Benchmark(quick_run / "benchmark", FULL.benchmark).stamp(bench["constants"]))
