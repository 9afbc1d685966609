"""Loose pins on the calibrated default (docs/calibration.md), so a change that breaks
the paper's shape is caught."""

import numpy as np

from gfm_env.evaluate import score
from gfm_env.experiments.fig5 import fig5_response
from gfm_env.linear import critical_gain, modes
from gfm_env.paper import FIG5_DAMPED_MP, REFERENCE_MP
from gfm_env.parameters import ModelConfig, preset
from gfm_env.scenarios import fig5_disturbance
from gfm_env.simulator import System, get_system, simulate

GAINS = np.arange(0.003, 0.0221, 0.001)


def optimum(topology):
    J = score(get_system(topology), None, GAINS).J
    return GAINS[int(np.argmin(J))], J


def test_interior_optimum_in_s1():
    mp_opt, J = optimum("S1")
    assert 0.006 < mp_opt < 0.019
    assert J[0] > 1.5 * J.min() and J[-1] > 1.1 * J.min()  # a real valley, not a flat line


def test_optimum_moves_with_topology_in_the_papers_order():
    opt = {t: optimum(t)[0] for t in ("S1", "S2", "S3")}
    assert opt["S1"] <= opt["S2"] <= opt["S3"] and opt["S1"] < opt["S3"]


def test_large_gain_is_less_damped():
    system = System("S1")
    zeta = {mp: modes(system, mp, gfm_only=True)["damping"][0] for mp in (FIG5_DAMPED_MP, REFERENCE_MP)}
    assert zeta[REFERENCE_MP] < zeta[FIG5_DAMPED_MP] - 0.03
    # Time domain, paper Fig. 5 event: the inverter loop swings harder and longer at 0.0235.
    tr = simulate(system, fig5_disturbance(size=0.2), np.array([FIG5_DAMPED_MP, REFERENCE_MP]), t_end=10.0)
    rel = np.abs(tr.dw_gfm - tr.dw_coi[..., None])
    late = (tr.t >= 2.0) & (tr.t < 10.0)
    assert rel[1, late].max() > 1.5 * rel[0, late].max()


def test_fig5_oscillates_at_the_heuristic_gain_only_with_the_measurement_delay():
    """Paper Fig. 5 (issue 10's criterion (a)): after trip 26-28 with +20 % load, 20 s,
    peak-to-peak GFM frequency over 15-20 s. Measured: 2.8e-4 Hz at 0.0125, 0.98 Hz at
    0.0235; without the one-cycle average both stay below 1e-3 Hz, as in the v1 model."""
    gains = [FIG5_DAMPED_MP, REFERENCE_MP]
    _, pp = fig5_response(get_system("S1"), gains)
    assert pp[0] <= 1e-3 and pp[1] >= 0.3
    for cfg in (ModelConfig().replace(p_avg_cycles=None), preset("v1")):
        _, pp = fig5_response(System("S1", cfg), gains)
        assert np.all(pp <= 1e-3)


def test_critical_gain_lies_between_the_two_fig5_gains():
    """The linearised S1 loses stability at 0.0222 (just above the action range) with the
    delay; the v1 model stays stable up to 0.05 at least."""
    mp_c = critical_gain(get_system("S1"))
    assert FIG5_DAMPED_MP < mp_c < REFERENCE_MP
    assert critical_gain(System("S1", preset("v1")), step=0.005) == float("inf")


def test_calibration_grid_runs_every_combination_and_refuses_unknown_knobs(tmp_path, capsys):
    import pytest

    from gfm_env.experiments.calibrate import main, parse_grid

    variants = parse_grid(["inertia_scale=0.35,0.37", "p_avg_cycles=1,none"])
    assert [v.model for v in variants] == [
        {"inertia_scale": 0.35, "p_avg_cycles": 1}, {"inertia_scale": 0.35, "p_avg_cycles": None},
        {"inertia_scale": 0.37, "p_avg_cycles": 1}, {"inertia_scale": 0.37, "p_avg_cycles": None}]
    for bad, match in ((["Xf=0.1"], "--grid"), (["Xe"], "not KNOB="), (["p_avg_cycles=0"], "p_avg_cycles")):
        with pytest.raises(SystemExit) as exc:
            main(["--grid", *bad, "--out", str(tmp_path / "c.csv")])
        assert exc.value.code == 2 and match in capsys.readouterr().err
    main(["--grid", "p_avg_cycles=1,none", "--step", "0.019", "--out", str(tmp_path / "c.csv")])
    from gfm_env.results import read_csv

    rows = read_csv(tmp_path / "c.csv")
    assert [r["fig5_met"] for r in rows] == ["True", "False"]  # the delay is what makes Fig. 5


def test_jacobian_has_no_entries_from_the_anti_windup_kink():
    """The limiter integrators held at their bound at equilibrium get zero rows (they do not
    move in that mode); a central difference across the kink used to put -3.5e4 to -5e6 /s
    on the diagonal. What is left are the model's own modes, the fastest the measurement
    filters and the P delay (-100 to -130 /s)."""
    from gfm_env.linear import held_states, jacobian

    system = get_system("S1")
    held = held_states(system)
    for block in ("xpmax", "xqmin"):
        assert held[system.layout.block("gfm", block)].all()
    A = jacobian(system, 0.011)
    assert np.all(A[held] == 0)
    lam = np.linalg.eigvals(A)
    assert -150.0 < lam.real.min() < -100.0
    assert np.diag(A).min() > -150.0
