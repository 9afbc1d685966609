"""Metrics on synthetic signals with known answers."""

import numpy as np
import pytest

from gfm_env.metrics import PAPER_WEIGHTS, CostSpec, cost_terms, nan_to, standard_metrics, total_cost

DT = 0.01
T = np.arange(0, 10 + DT / 2, DT)


def test_ramp():
    f = 60 + 0.02 * T  # 0.02 Hz/s
    terms = cost_terms(f, DT)
    assert terms["R_mean"] == pytest.approx(0.02)
    assert terms["R_max"] == pytest.approx(0.02)
    assert terms["F_final"] == pytest.approx(0.2)  # at t = 10 s
    # E = (1/T) Σ ½ (0.02 t)^2 ≈ (1/T) ∫ ... / dt
    assert terms["E_avg"] == pytest.approx(np.sum(0.5 * (0.02 * T) ** 2) / 10.0)


def test_step_and_final_window():
    f = np.where(T < 7.0, 59.9, 60.0)  # back at nominal before the last 2 s
    terms = cost_terms(f, DT)
    assert terms["F_final"] == 0.0
    assert terms["R_max"] == pytest.approx(0.1 / DT)
    assert terms["R_mean"] == pytest.approx(0.1 / DT / (len(T) - 1))
    assert cost_terms(np.where(T < 9.0, 60.0, 59.95), DT)["F_final"] == pytest.approx(0.05)


def test_damped_sine():
    a, sigma, w = 0.1, 0.5, 2 * np.pi
    f = 60 + a * np.exp(-sigma * T) * np.sin(w * T)
    terms = cost_terms(f, DT, v_inertia=2.0)
    # ∫ a² e^{-2σt} sin² ≈ a²/(4σ) for σ << ω; sampled sum ≈ integral / dt.
    assert terms["E_avg"] * 10.0 * DT == pytest.approx(a**2 / (4 * sigma), rel=0.02)
    assert terms["R_max"] == pytest.approx(a * w, rel=0.01)
    t_fine = np.linspace(8.0, 10.0, 200001)
    envelope_max = np.max(a * np.exp(-sigma * t_fine) * np.abs(np.sin(w * t_fine)))
    assert terms["F_final"] == pytest.approx(envelope_max, rel=1e-3)
    m = standard_metrics(f, DT)
    assert m["peak_dev_hz"] == pytest.approx(a * np.exp(-sigma * 0.25), rel=0.01)
    assert m["t_nadir"] == pytest.approx(0.75, abs=0.02)


def test_standard_metrics_on_a_first_order_drop():
    f = 60 - 0.2 * (1 - np.exp(-T / 1.0))
    m = standard_metrics(f, DT)
    assert m["nadir_hz"] == pytest.approx(-0.2 * (1 - np.exp(-10)), rel=1e-6)
    assert m["rocof_hz_s"] == pytest.approx(0.2 * (1 - np.exp(-0.5)) / 0.5, rel=1e-6)
    # 2 % of the excursion from the final value: |f - f(T)| = 0.2 (e^{-t} - e^{-10}) < 0.004.
    assert m["settling_time"] == pytest.approx(-np.log(0.02 + np.exp(-10)), abs=0.02)


def test_constant_signal_is_zero_cost_and_batched_shapes():
    f = np.full((3, len(T)), 60.0)
    terms = cost_terms(f, DT)
    assert all(np.all(v == 0) for v in terms.values())
    assert terms["E_avg"].shape == (3,)


def test_total_cost_weights_and_normalisation():
    raw = {"E_avg": np.array([2.0]), "R_mean": np.array([1.0]), "R_max": np.array([4.0]), "F_final": np.array([0.5])}
    ref = {"E_avg": 1.0, "R_mean": 1.0, "R_max": 2.0, "F_final": 1.0}
    J, norm = total_cost(raw, ref)
    assert norm["R_max"][0] == 2.0
    assert J[0] == pytest.approx(6 * 2 + 1 * 1 + 0.0015 * 2 + 35 * 0.5)
    J_ref, _ = total_cost(ref, ref)
    assert J_ref == pytest.approx(sum(PAPER_WEIGHTS.values()))


def test_bad_metric_input():
    with pytest.raises(ValueError, match="dt"):
        cost_terms(np.ones(10), 0.0)
    with pytest.raises(ValueError, match="reference"):
        total_cost({k: 1.0 for k in PAPER_WEIGHTS}, {**{k: 1.0 for k in PAPER_WEIGHTS}, "F_final": 0.0})
    with pytest.raises(ValueError, match="weights"):
        CostSpec(weights={"E_avg": 1.0})
    with pytest.raises(ValueError, match="signal"):
        CostSpec(signal="bus")


@pytest.mark.parametrize("bad", [None, np.nan, np.inf, -np.inf])
def test_nan_to_matches_numpy(bad):
    """The scoring's NaN replacement gives np.nan_to_num's values, finite input or not."""
    x = np.linspace(-1.0, 1.0, 7)
    if bad is not None:
        x[3] = bad
    for value in (0.0, 9.0):
        assert np.array_equal(nan_to(x, value), np.nan_to_num(x, nan=value))
