"""The code hash covers what a job's entry points reach, found from the code itself (gfm_env.codehash)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from gfm_env.codehash import closure, entry_name
from gfm_env.provenance import code_hash

ROOT = Path(__file__).resolve().parents[1]
#: Two jobs' entry points: the weights study's simulation step (it reaches the sweep and the
#: critical gain of gfm_env.linear) and the spatial study's oracle step (the vector oracle).
WEIGHTS = "gfm_env.experiments.weights:WeightsStudy.simulate"
SPATIAL = "gfm_env.experiments.spatial:SpatialStudy.oracle"


@pytest.fixture
def tree(tmp_path):
    dst = tmp_path / "src"
    for pkg in ("gfm_env", "agents"):
        shutil.copytree(ROOT / pkg, dst / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert text.count(old) == 1, f"{old!r} is not once in {path.name}: the test needs a new edit"
    path.write_text(text.replace(old, new))


#: An edit in each module a job reaches that moves a number (file, old text, new text, jobs it stales).
NUMBER_EDITS = [
    ("gfm_env/actions.py", "return lo + 0.5 * (a + 1.0) * (hi - lo)", "return lo + 0.5 * (a + 1.0) * (hi - lo) * 0.999",
     (WEIGHTS, SPATIAL)),
    ("gfm_env/linear.py", "keep = (lam.imag > 0.1)", "keep = (lam.imag > 0.2)", (WEIGHTS,)),
    ("gfm_env/experiments/spatial.py", "common = CostTable(common_cfg, cache, executor=self.executor)",
     "common = CostTable(common_cfg, cache, executor=self.executor, batch=128)", (SPATIAL,)),
    ("gfm_env/devices.py", "return (0.0, tau) if order == 0 else (-1.0, tau / 2.0)",
     "return (0.0, tau) if order == 0 else (-1.0, tau / 3.0)", (WEIGHTS, SPATIAL)),
    ("gfm_env/data/bus.csv", "1,2,PV,1.045,", "1,2,PV,1.046,", (WEIGHTS, SPATIAL)),
]


def test_the_copy_hashes_like_the_tree_it_came_from(tree):
    for job in (WEIGHTS, SPATIAL):
        assert code_hash([job], tree) == code_hash([job], ROOT)


@pytest.mark.parametrize("rel, old, new, jobs", NUMBER_EDITS, ids=[e[0] for e in NUMBER_EDITS])
def test_a_number_moved_in_a_module_a_job_reaches_stales_it(tree, rel, old, new, jobs):
    before = {job: code_hash([job], tree) for job in (WEIGHTS, SPATIAL)}
    _edit(tree / rel, old, new)
    after = {job: code_hash([job], tree) for job in (WEIGHTS, SPATIAL)}
    for job in (WEIGHTS, SPATIAL):
        assert (after[job] != before[job]) == (job in jobs), (rel, job)
        if job in jobs:  # the stamp names the file
            assert rel in closure([job], tree).parts


def test_docstrings_comments_and_modules_outside_the_closure_change_nothing(tree):
    before = {job: code_hash([job], tree) for job in (WEIGHTS, SPATIAL)}
    _edit(tree / "gfm_env/actions.py", '"""Actions in [-1, 1] onto ``value_range`` (linearly)."""',
          '"""An edited docstring."""\n    # an added comment')
    _edit(tree / "gfm_env/linear.py", "    keep = (lam.imag > 0.1)",
          "    # an added comment\n    keep = (lam.imag > 0.1)")
    (tree / "gfm_env/data/README.md").write_text("an edited data README\n")
    # Outside both closures: the benchmark's report, and a module no job imports.
    _edit(tree / "gfm_env/experiments/benchmark_report.py", "def _cell(r: dict[str, Any] | None, digits: int = 1,",
          "def _cell(r: dict[str, Any] | None, digits: int = 2,")
    (tree / "gfm_env/unused_module.py").write_text("X = 1\n")
    assert {job: code_hash([job], tree) for job in (WEIGHTS, SPATIAL)} == before


def test_a_study_step_does_not_reach_the_report_of_another_step(tree):
    """A method entry follows its own calls on self, not every method of its class: editing the
    report code leaves the benchmark's expensive steps fresh, and stales its report."""
    steps = ["gfm_env.experiments.benchmark:Benchmark.fit_constants", "gfm_env.experiments.benchmark:Benchmark.oracle",
             "gfm_env.experiments.benchmark:Benchmark.search", "gfm_env.experiments.benchmark:Benchmark.train"]
    report = "gfm_env.experiments.benchmark:Benchmark.episodes"
    before = {s: code_hash([s], tree) for s in [*steps, report]}
    _edit(tree / "gfm_env/experiments/benchmark_report.py", 'r["vs_tuned_constant"] = r["J_total"] - tc',
          'r["vs_tuned_constant"] = r["J_total"] - 2 * tc')
    assert all(code_hash([s], tree) == before[s] for s in steps)
    assert code_hash([report], tree) != before[report]


def test_strings_that_name_code_or_data_count_as_references(tree):
    """A tuner's factory ("agents.esc:RelayESC") and a data folder ("hyperparams") are reached."""
    search = "gfm_env.experiments.benchmark:Benchmark.search"
    parts = closure([search], tree).parts
    assert "agents/esc.py" in parts and "agents/hyperparams/sac.yml" in parts
    before = code_hash([search], tree)
    _edit(tree / "agents/hyperparams/sac.yml", "learning_rate", "learning_rate ")  # yaml-equal, bytes differ
    assert code_hash([search], tree) != before


def test_entry_points_are_named_and_bad_ones_refused():
    from gfm_env.experiments.benchmark import Benchmark
    from gfm_env.experiments.oracle import charged_chunk

    assert entry_name(charged_chunk) == "gfm_env.experiments.oracle:charged_chunk"
    assert entry_name(Benchmark.fit_constants) == "gfm_env.experiments.benchmark:Benchmark.fit_constants"
    f = lambda: 1  # noqa: E731
    assert entry_name(f) == f"test_codehash:{f.__qualname__}@{f.__code__.co_firstlineno}"
    with pytest.raises(ValueError, match="defines no 'nosuch'"):
        closure(["gfm_env.paper:nosuch"], ROOT)
    with pytest.raises(ValueError, match="defines no method 'nosuch'"):
        closure(["gfm_env.experiments.benchmark:Benchmark.nosuch"], ROOT)
    with pytest.raises(ValueError, match="is not a module"):
        closure(["gfm_env.nosuch:f"], ROOT)
    with pytest.raises(TypeError, match="module:Qualname"):
        entry_name("no colon")
