"""The engine against an independent integrator and against a stored known-good trajectory.

``solve_ivp`` (DOP853, rtol 1e-10) integrates the same equations with none of the
solver's machinery (no frozen limiter modes, no switch location, no projection), so the
live comparison checks the integrator. The stored file checks the equations: it was made
by ``python scripts/make_reference.py`` and changes only when the model does on purpose.
"""

from pathlib import Path

import numpy as np
import pytest

from gfm_env.reference import reference_events, reference_simulation
from gfm_env.simulator import get_system, simulate

DATA = Path(__file__).parent / "data" / "reference_trajectory.npz"
MP = 0.011
#: Largest frequency error at default tolerances [pu]. Measured on the default (v2) model:
#: 6e-8 to 1.2e-7 on the smooth events, 2.6e-7 on the Pmax + Imax event (1.8e-6 before
#: current-limit switches were located).
TOLERANCE = {"load_step": 2e-7, "line_trip": 2e-7, "pulse": 2e-7, "pmax_imax": 4e-7}
#: Error at rtol 1e-8: convergence onto the reference, down to where the switches are
#: located (within H_EVENT = 0.1 ms): 5e-10 to 9e-10 on the smooth events; with switches
#: the location sets the floor: 1.6e-7 measured, and 7.3e-7 with Xe 0.07 (it does not
#: shrink with the tolerance, so the bound is the issue's 1e-6).
TIGHT = {"load_step": 1e-8, "line_trip": 1e-8, "pulse": 1e-8, "pmax_imax": 1e-6}


@pytest.fixture(scope="module")
def references():
    system = get_system("S1")
    return {key: reference_simulation(system, ev, MP) for key, ev in reference_events().items()}


@pytest.mark.parametrize("key", list(TOLERANCE))
def test_engine_matches_solve_ivp(references, key):
    system, ev, ref = get_system("S1"), reference_events()[key], references[key]
    tr = simulate(system, ev, MP)
    err = max(np.max(np.abs(tr.dw_gfm[0] - ref["dw_gfm"])), np.max(np.abs(tr.dw_sg[0] - ref["dw_sg"])))
    assert err < TOLERANCE[key]
    # Tighter tolerances converge onto the independent reference.
    tight = simulate(system, ev, MP, rtol=1e-8, atol=1e-11)
    assert np.max(np.abs(tight.dw_gfm[0] - ref["dw_gfm"])) < TIGHT[key]
    assert np.max(np.abs(ref["dw_gfm"])) > 1e-4  # the event really moves the frequencies


def test_the_pmax_imax_event_engages_both_limits():
    tr = simulate(get_system("S1"), reference_events()["pmax_imax"], MP, record="full")
    assert np.nanmax(tr.P_gfm) > get_system("S1").gfm.p.Pmax and np.nanmax(tr.n_limited) >= 1


def test_a_frequency_record_equals_the_full_one_while_the_p_limiter_acts():
    """A frequency-only record interpolates the P-limiter integrators only while a unit is
    in that limiter branch (``devices.OMEGA_STATES``); on the event that drives GFMs past
    Pmax it must still give the full record's frequencies, bit for bit."""
    system, event = get_system("S1"), reference_events()["pmax_imax"]
    full = simulate(system, event, MP, record="full")
    frequency = simulate(system, event, MP)
    assert np.array_equal(frequency.dw_gfm, full.dw_gfm) and np.array_equal(frequency.dw_sg, full.dw_sg)


@pytest.mark.parametrize("key", list(TOLERANCE))
def test_engine_holds_to_the_stored_trajectory(key):
    stored = np.load(DATA)
    assert float(stored["mp"]) == MP
    tr = simulate(get_system("S1"), reference_events()[key], MP)
    every = int(round((stored["t"][1] - stored["t"][0]) / (tr.t[1] - tr.t[0])))
    assert np.allclose(tr.t[::every], stored["t"])
    assert np.max(np.abs(tr.dw_coi[0, ::every] - stored[f"{key}_coi"])) < TOLERANCE[key]
    assert np.max(np.abs(tr.dw_gfm[0, ::every] - stored[f"{key}_gfm"])) < TOLERANCE[key]


@pytest.mark.parametrize("mp", [0.004, 0.011, 0.02])
def test_every_recorded_sample_respects_the_current_limit_in_force(mp):
    """A full record is computed, at every sample (breakpoints and switches included), from
    the current-limit set in force then: a limited GFM injects exactly Imax, an unlimited one
    at most Imax up to the switch location (a switch is located within H_EVENT = 0.1 ms; the
    current can pass Imax by 0.33 % in that time, measured on these events), and n_limited
    counts the GFMs at the limit. Before the fix, the sample at a network change showed the
    unlimited currents (1.62 Imax, n_limited 0 while units were limited)."""
    from gfm_env.scenarios import Disturbance, LineTrip, LoadChange

    system = get_system("S1")
    events = [reference_events()["pmax_imax"],
              Disturbance(loads=(LoadChange(0.8, t_off=5.0),), trips=(LineTrip("40-41", t=1.0),), name="big")]
    tr = simulate(system, events, mp, record="full")
    assert tr.stable.all()
    ratio = np.hypot(tr.P_gfm, tr.Q_gfm) / tr.V_gfm / system.gfm.p.Imax  # |I| / Imax per sample and GFM
    at_limit = (np.abs(ratio - 1.0) < 1e-9).sum(axis=-1)
    assert np.nanmax(ratio) <= 1.0 + 5e-3
    assert np.array_equal(tr.n_limited, at_limit)
    assert tr.n_limited.max() >= 2  # the events do drive units into the limit


@pytest.mark.parametrize("script", ["engine_bounds.py", "integrator_experiment.py", "check_engine.py"])
def test_the_engine_measurements_import_the_engines_own_pieces(script):
    """The research scripts time the engine's public pieces (no private names): they import."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "scripts" / script
    spec = importlib.util.spec_from_file_location(script[:-3], path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert callable(module.main)
    text = path.read_text()
    assert "from gfm_env.solver import _" not in text and "from gfm_env.integrate import _" not in text


def test_the_engine_check_tells_one_ulp_apart():
    """scripts/check_engine.py's comparison: bit for bit by default, within --rtol when given."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "scripts" / "check_engine.py"
    spec = importlib.util.spec_from_file_location("check_engine", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    a = {"x": np.array([1.0, np.nan, 3.0]), "n": np.array([5, 6])}
    b = {"x": np.array([np.nextafter(1.0, 2.0), np.nan, 3.0]), "n": np.array([5, 6])}
    assert module.compare(a, dict(a), 0.0) == []
    assert [d.split(":")[0] for d in module.compare(a, b, 0.0)] == ["x"]
    assert module.compare(a, b, 1e-12) == []
    assert module.compare(a, {"x": a["x"]}, 0.0) == ["n: missing now"]
