"""The weights study: optima, sensitivities and the Pareto front on terms with known answers, and
the quick study end to end (files, resume, the rule), with its bad flags named."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gfm_env.experiments.weights import Terms, check_weights, draw_weights, pareto_front, sensitivities
from gfm_env.provenance import status

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "gfm_env.experiments.cli", "weights"]


def quadratic_terms(centres=(0.006, 0.010, 0.014, 0.018)):
    mp = np.linspace(0.003, 0.022, 77)
    return Terms(mp, np.array([1.0 + 1e4 * (mp - c) ** 2 for c in centres])), np.array(centres)


def test_optimum_and_sensitivities_of_quadratic_terms():
    """With n_k = 1 + a (m - c_k)^2, J's minimiser is the weighted mean of the c_k: every
    candidate has a closed form to check against."""
    terms, c = quadratic_terms()
    w = np.array([6.0, 1.0, 0.5, 3.0])
    m, J = terms.optimum(w)
    m_star = float(w @ c / w.sum())
    assert m[0] == pytest.approx(m_star, abs=1e-8)
    assert J[0] == pytest.approx(float(w @ (1 + 1e4 * (m_star - c) ** 2)), rel=1e-9)
    rows = {(r["weight"], r["candidate"]): r["value"] for r in sensitivities(terms, w)}
    for i, name in enumerate(("E_avg", "R_mean", "R_max", "F_final")):
        dm = (c[i] - m_star) / w.sum()  # d m* / d w_i of the weighted mean
        assert rows[(name, "elasticity_mp")] == pytest.approx(abs(dm) * w[i] / m_star, rel=1e-5)
        share = w[i] * (1 + 1e4 * (m_star - c[i]) ** 2) / J[0]
        assert rows[(name, "elasticity_J")] == pytest.approx(share, rel=1e-8)
        assert rows[(name, "finite_10pct_mp")] == pytest.approx(rows[(name, "elasticity_mp")], rel=0.1)
    assert sum(rows[(n, "elasticity_J")] for n in ("E_avg", "R_mean", "R_max", "F_final")) == pytest.approx(1.0)


def test_pareto_front_is_the_gains_no_other_beats_in_every_term():
    terms, c = quadratic_terms()
    front = pareto_front(terms.n)
    on = terms.mp[front]
    assert on.min() >= c.min() - 0.00025 and on.max() <= c.max() + 0.00025  # between the terms' own minimisers
    assert not front[0] and not front[-1] and front[np.argmin(np.abs(terms.mp - 0.012))]
    assert pareto_front(np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])).tolist() == [True, False, False]


def test_drawn_weights_stay_in_their_box_and_include_its_corners():
    w0 = np.array([6.0, 1.0, 0.0015, 35.0])
    draws = draw_weights(w0, 2.0, 500, seed=1)
    assert draws.shape == (516, 4)
    ratio = draws / w0
    assert np.all((ratio >= 0.5 - 1e-12) & (ratio <= 2.0 + 1e-12))
    assert {tuple(r) for r in np.round(ratio[-16:], 12)} == {(a, b, c, d) for a in (0.5, 2.0) for b in (0.5, 2.0)
                                                             for c in (0.5, 2.0) for d in (0.5, 2.0)}
    assert np.array_equal(draws, draw_weights(w0, 2.0, 500, seed=1))
    for bad, match in (((1.0, 2.0, 3.0), "4 numbers"), ((1.0, -1.0, 1.0, 1.0), "R_mean must be a finite number"),
                       ((1.0, float("nan"), 1.0, 1.0), "finite"), ((0.0, 0.0, 0.0, 0.0), "not all be 0")):
        with pytest.raises(ValueError, match=match):
            check_weights(bad)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("weights")
    res = subprocess.run([*CLI, "--quick", "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    return out, res.stdout


def test_quick_study_writes_its_files_the_table_and_the_rule(quick):
    out, stdout = quick
    for name in ("weights_terms.csv", "weights_sensitivity.csv", "weights_pareto.csv", "weights_samples.csv",
                 "weights.md", "weights.png", "run.json"):
        assert status(out / name) == "ok", name
    md = (out / "weights.md").read_text()
    assert "elasticity_mp" in md and "Pareto front" in md and "Rule: any weights within a factor 2" in md
    assert "relay step, K = 0.0019 pu" in md and md in stdout
    before = (out / "weights_terms.csv").stat().st_mtime_ns
    subprocess.run([*CLI, "--quick", "--out", str(out)], cwd=ROOT, check=True, capture_output=True, timeout=600)
    assert (out / "weights_terms.csv").stat().st_mtime_ns == before  # the simulation is reused
    subprocess.run([*CLI, "--quick", "--factor", "1.5", "--out", str(out)], cwd=ROOT, check=True,
                   capture_output=True, timeout=600)
    assert (out / "weights_terms.csv").stat().st_mtime_ns == before  # another factor redoes the analysis only
    assert "within a factor 1.5" in (out / "weights.md").read_text()


@pytest.mark.parametrize("args, flag", [(["--weights", "6", "1", "35"], "--weights"),
                                        (["--weights", "6", "-1", "0.0015", "35"], "--weights"),
                                        (["--weights", "6", "nan", "0.0015", "35"], "--weights"),
                                        (["--factor", "1"], "--factor"), (["--factor", "0.5"], "--factor"),
                                        (["--samples", "0"], "--samples"), (["--step", "0"], "--step"),
                                        (["--step", "0.01"], "step must be in")])
def test_bad_flags_name_themselves(args, flag, tmp_path):
    res = subprocess.run([*CLI, *args, "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and flag in res.stderr and "Traceback" not in res.stderr, res.stderr
