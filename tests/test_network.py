"""Network: Y-bus conventions, Newton power flow against the tables, the reduction."""

import numpy as np
import pytest

from gfm_env.case68 import load_case68, reference_power_flow
from gfm_env.devices import GFMSizing, ModelConfig
from gfm_env.network import PowerFlowError, build_ybus, is_connected, newton_power_flow
from gfm_env.scenarios import Disturbance, LineTrip, LoadChange
from gfm_env.simulator import System


def test_ybus_tap_at_from_bus():
    case = load_case68()
    k = case.branch_index("54-1")  # transformer, tap 1.025 listed from the network bus 54
    Y = build_ybus(case)
    y = 1 / (case.r[k] + 1j * case.x[k])
    i54, i1 = case.bus_index[54], case.bus_index[1]
    # Bus 1 only connects through this transformer, so its diagonal is y; bus 54 sees y/tap^2.
    assert Y[i1, i1] == pytest.approx(y)
    assert Y[i54, i1] == pytest.approx(-y / 1.025)
    assert np.allclose(Y, Y.T)


def test_power_flow_matches_tables():
    system = System("S1", ModelConfig(sizing=GFMSizing(dispatch=0.0)))
    ref = reference_power_flow()
    V = system.pf.V
    assert system.pf.mismatch < 1e-10
    assert np.max(np.abs(np.abs(V) - ref["V"])) < 1e-6
    assert np.max(np.abs(np.degrees(np.angle(V)) - ref["angle_deg"])) < 1e-5  # table has 6 decimals
    case = system.case
    S = system.pf.S_inj + case.p_load + 1j * case.q_load
    assert np.max(np.abs(S.real - ref["Pg"])) < 1e-6
    assert np.max(np.abs(S.imag - ref["Qg"])) < 1e-6


def test_power_flow_raises_when_it_cannot_converge():
    case = load_case68()
    Y = build_ybus(case)
    pg = np.zeros(case.n_bus)
    pg[[case.bus_index[b] for b in case.gen_bus]] = case.pg
    with pytest.raises(PowerFlowError, match="did not converge"):
        newton_power_flow(Y, case.bus_type, case.v_set, pg - 20 * case.p_load, -20 * case.q_load)


def test_gfm_dispatch_rebalances_sg():
    system = System("S1")
    case = system.case
    p_gfm = system.gfm.Pset * system.gfm.S
    slack = system.pf.S_inj.real[case.bus_index[16]]
    assert p_gfm.sum() > 30  # 35 GFMs at 0.3 x load, dispatch 0.7
    assert 0 < slack < 33.6  # the slack is scaled down with the other SGs, not driven negative


@pytest.mark.parametrize("topology", ["S1", "S3"])
def test_reduction_matches_full_network(topology):
    system = System(topology)
    rng = np.random.default_rng(0)
    E = (1 + 0.05 * rng.standard_normal(51)) * np.exp(1j * 0.2 * rng.standard_normal(51))
    ev = Disturbance(loads=(LoadChange(0.1, buses=(17, 41)),), trips=(LineTrip("40-41"),))
    for dist in (None, ev):
        I_full, _ = system.full_network_solve(E, dist, t=0.0)
        I_red = system.network_at(dist, 0.0) @ E
        assert np.max(np.abs(I_full - I_red)) < 1e-9


def test_connectivity():
    case = load_case68()
    assert is_connected(case, [case.branch_index("26-28")])
    assert not is_connected(case, [case.branch_index("54-1")])  # G1's step-up


def test_the_network_does_not_depend_on_the_blas_thread_count(tmp_path):
    """The power flow and the reduced matrices are computed on one BLAS thread whatever
    OPENBLAS_NUM_THREADS says (the tests pin it to 1; on two threads both came out
    different in round-off before), so a process that does not pin BLAS gets the same bits."""
    import os
    import subprocess
    import sys

    code = ("import sys, numpy as np; from gfm_env.system import System; "
            "from gfm_env.scenarios import Disturbance, LineTrip, LoadChange; s = System('S1'); "
            "ev = Disturbance(loads=(LoadChange(0.1, t_off=5.0),), trips=(LineTrip('26-28', 1.0),)); "
            "np.savez(sys.argv[1], x0=s.x0, Y=s.network_at(ev, 2.0))")
    out = tmp_path / "two_threads.npz"
    subprocess.run([sys.executable, "-c", code, str(out)], check=True, timeout=300,
                   env={**os.environ, "OPENBLAS_NUM_THREADS": "2"})
    two = np.load(out)
    system = System("S1")
    event = Disturbance(loads=(LoadChange(0.1, t_off=5.0),), trips=(LineTrip("26-28", 1.0),))
    assert np.array_equal(two["x0"], system.x0)
    assert np.array_equal(two["Y"], system.network_at(event, 2.0))
