"""Simulator: equilibrium, engines, batching, convergence, droop physics, bad input."""

import numpy as np
import pytest

from gfm_env.evaluate import score
from gfm_env.parameters import preset
from gfm_env.scenarios import Disturbance, LineTrip, LoadChange, default_disturbance
from gfm_env.simulator import OMEGA_LIMIT, System, get_system, simulate


@pytest.mark.parametrize("topology", ["S1", "S2", "S3", "S4"])
@pytest.mark.parametrize("mp", [0.003, 0.022])
def test_stationary_start(topology, mp):
    system = get_system(topology)
    Y = system.network_at(None, 0.0)
    dx = system.derivatives(system.x0[None], Y, np.full((1, system.n_gfm), mp))
    assert np.max(np.abs(dx)) < 1e-9


@pytest.mark.parametrize("model", ["default", "v1"])
def test_no_disturbance_stays_put(model):
    """Without a disturbance nothing moves beyond the integration tolerance, and the drift
    falls to round-off as the tolerance tightens. The default model's P-measurement delay
    (a mode near -120/s) holds the explicit step at its stability boundary, where the
    step-size controller lets round-off grow to the tolerance: 4.8e-8 pu at the default
    atol 1e-8 (v1 model: 3.5e-13), 9e-13 at rtol 1e-10, atol 1e-12."""
    system = get_system("S1", preset(model))
    tr = simulate(system, Disturbance(), 0.011, t_end=5.0)
    assert np.max(np.abs(tr.dw_gfm)) < 1e-7 and np.max(np.abs(tr.dw_sg)) < 1e-7
    tight = simulate(system, Disturbance(), 0.011, t_end=5.0, rtol=1e-10, atol=1e-12)
    assert np.max(np.abs(tight.dw_gfm)) < 1e-11 and np.max(np.abs(tight.dw_sg)) < 1e-11
    if model == "v1":  # no stiff delay: the equilibrium holds to round-off at default tolerances
        assert np.max(np.abs(tr.dw_gfm)) < 1e-10


def test_engines_agree_and_batch_rows_equal_single_runs():
    system = get_system("S1")
    events = [default_disturbance(), Disturbance(loads=(LoadChange(0.05, buses=(41, 42)),),
                                                 trips=(LineTrip("40-41", t=1.0),))]
    mps = np.array([0.006, 0.018])
    batch = simulate(system, events, mps, t_end=4.0)
    for i in range(2):
        single = simulate(system, events[i], mps[i], t_end=4.0)
        assert np.array_equal(single.dw_gfm[0], batch.dw_gfm[i])  # rows are independent
    # The engines integrate the same right-hand side and differ only in step control.
    tight = {"rtol": 1e-9, "atol": 1e-11, "t_end": 4.0}
    ref = simulate(system, events, mps, engine="numpy", **tight)
    assert np.max(np.abs(ref.dw_gfm - simulate(system, events, mps, **tight).dw_gfm)) < 1e-7
    # Default tolerances: ~1e-7 pu on the pulse; the second event drives three GFMs into
    # current limit, whose switching the step control does not locate (a few 1e-5 pu).
    err = np.abs(ref.dw_gfm - batch.dw_gfm).max(axis=(1, 2))
    assert err[0] < 1e-6 and err[1] < 1e-4


def test_per_gfm_gains():
    system = get_system("S1")
    mp = np.full((1, system.n_gfm), 0.011)
    mp[0, :10] = 0.02
    tr = simulate(system, None, mp, t_end=2.0)
    assert tr.mp.shape == (1, 35) and tr.stable[0]
    uniform = simulate(system, None, 0.011, t_end=2.0)
    assert not np.allclose(tr.dw_gfm, uniform.dw_gfm)


def test_tolerance_and_step_halving_change_cost_little():
    system = get_system("S1")
    J = {}
    for label, kw in {"rtol": {"rtol": 1e-5}, "rtol/2": {"rtol": 5e-6},
                      "h": {"fixed_step": 0.004}, "h/2": {"fixed_step": 0.002}}.items():
        J[label] = score(system, None, 0.011, **kw).J[0]
    assert abs(J["rtol/2"] / J["rtol"] - 1) < 1e-3
    assert abs(J["h/2"] / J["h"] - 1) < 1e-3
    assert abs(J["h/2"] / J["rtol/2"] - 1) < 1e-3


def test_droop_steady_state():
    """Sustained step, limiters inactive: Δf = -ΔP / (Σ S_gfm/mp + Σ D)."""
    system = get_system("S1")
    size, mp = 0.05, 0.011
    # 30 s: the SG electromechanical modes (zeta ~ 0.01 at 2 Hz) need ~20 s to die out.
    tr = simulate(system, Disturbance(loads=(LoadChange(size),)), mp, t_end=30.0)
    dP = size * system.case.p_load.sum()
    expected = -dP / (system.gfm.S.sum() / mp + system.sg.D.sum())
    # Constant-admittance loads draw less at the lower voltages: a few percent less ΔP.
    assert tr.dw_coi[0, -1] == pytest.approx(expected, rel=0.05)
    # Settled: every unit at the COI frequency to 0.1 % of the offset.
    assert np.ptp(tr.dw_gfm[0, -100:]) < 1e-3 * abs(expected)
    assert np.max(np.abs(tr.dw_gfm[0, -1] - tr.dw_coi[0, -1])) < 1e-3 * abs(expected)


def test_divergence_is_a_result_not_a_crash():
    system = get_system("S1")
    events = [default_disturbance(), Disturbance(loads=(LoadChange(1.5),))]  # +150 %: loses synchronism
    for engine in ("numba", "numpy"):
        tr = simulate(system, events, 0.011, t_end=5.0, engine=engine)
        assert tr.stable.tolist() == [True, False]
        assert np.isfinite(tr.t_fail[1]) and np.isinf(tr.t_fail[0])
        assert np.all(np.isfinite(tr.dw_coi[0]))  # the NaN stays in its row
        k = np.searchsorted(tr.t, tr.t_fail[1])
        assert np.all(np.isnan(tr.dw_coi[1, k + 1:]))
        assert np.all(np.abs(tr.dw_sg[1, :k - 1]) <= OMEGA_LIMIT)


def test_same_call_same_numbers():
    system = get_system("S3")
    a = simulate(system, None, [0.004, 0.02], t_end=3.0)
    b = simulate(system, None, [0.004, 0.02], t_end=3.0)
    assert np.array_equal(a.dw_gfm, b.dw_gfm)


def test_full_record():
    system = get_system("S1")
    tr = simulate(system, None, 0.011, t_end=1.0, record="full")
    assert tr.P_gfm.shape == (1, 101, 35)
    # At t = 0+ the voltage-source GFMs pick up most of the step before any control acts.
    assert np.all(tr.P_gfm[0, 0] > system.gfm.Pset + 0.02)
    assert np.all(tr.V_gfm > 0.8)
    assert tr.frequency_hz("gfm").shape == (1, 101, 35)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda s: simulate(s, Disturbance(loads=(LoadChange(0.1, buses=(99,)),))), "LoadChange buses=99"),
        (lambda s: simulate(s, Disturbance(trips=(LineTrip("1-2"),))), "branch 1-2"),
        (lambda s: simulate(s, Disturbance(trips=(LineTrip("54-1"),))), "island"),
        (lambda s: simulate(s, None, 0.0), "mp must be finite and > 0"),
        (lambda s: simulate(s, None, -0.01), "mp must be finite and > 0"),
        (lambda s: simulate(s, None, float("nan")), "mp must be finite and > 0"),
        (lambda s: simulate(s, None, np.ones((1, 3))), r"mp must be a scalar"),
        (lambda s: simulate(s, None, 0.01, t_end=0.0), "t_end"),
        (lambda s: simulate(s, None, 0.01, t_end=-1.0), "t_end"),
        (lambda s: simulate(s, Disturbance(loads=(LoadChange(-1.5),))), "negative"),
        (lambda s: simulate(s, None, 0.01, engine="fortran"), "engine"),
        (lambda s: System("S9"), "topology must be one of"),
        (lambda s: simulate(get_system("S2"), Disturbance(trips=(LineTrip("26-28"),))), "already out"),
    ],
)
def test_bad_input_names_the_parameter(call, match):
    system = get_system("S1")
    with pytest.raises(ValueError, match=match):
        call(system)


def test_bad_disturbance_fields():
    with pytest.raises(ValueError, match="t_off"):
        LoadChange(0.1, t_on=2.0, t_off=1.0)
    with pytest.raises(ValueError, match="power_factor"):
        LoadChange(0.1, power_factor=1.5)
    with pytest.raises(ValueError, match="t must be"):
        LineTrip("26-28", t=-1.0)
    with pytest.raises(ValueError, match="'from-to'"):
        get_system("S1").validate(Disturbance(trips=(LineTrip("2628"),)))


@pytest.mark.slow
def test_first_process_on_a_machine_gets_the_numbers_of_every_later_one(tmp_path):
    """A copy of the package with no compile cache: the process that finds it empty (and
    has the engine compiled, :func:`gfm_env.solver.ensure_compiled`) and the next one,
    which loads the cache, give the same bits on an event that reaches Imax. Before the
    engine was always run from the cache, the first differed by ~1e-13 pu and 36 calls."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    import gfm_env

    shutil.copytree(Path(gfm_env.__file__).parent, tmp_path / "gfm_env",
                    ignore=shutil.ignore_patterns("__pycache__"))
    code = ("import hashlib; from gfm_env.reference import reference_events; "
            "from gfm_env.simulator import get_system, simulate; "
            "tr = simulate(get_system('S1'), reference_events()['pmax_imax'], 0.011); "
            "print(tr.stats.n_fev, hashlib.sha256(tr.dw_gfm.tobytes() + tr.dw_sg.tobytes()).hexdigest())")
    runs = [subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True,
                           env={"PATH": "", "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(tmp_path)}).stdout
            for _ in range(2)]
    assert (tmp_path / "gfm_env" / "__pycache__").exists()
    assert runs[0] == runs[1] and runs[0].strip()
