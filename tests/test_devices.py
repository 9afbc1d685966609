"""Devices: REGFM_A1 reduces to the paper's (2a)-(2d); parameters are validated."""

import numpy as np
import pytest

from gfm_env.case68 import OMEGA_B
from gfm_env.devices import GFMSizing, ModelConfig, REGFMA1Params, preset
from gfm_env.simulator import System


def test_regfm_a1_reduces_to_paper_equations():
    tau, kpv = 0.02, 0.4
    cfg = ModelConfig(gfm=REGFMA1Params(kpv=kpv, kiv=8.0, mq=0.04).unlimited(tau=tau))
    system = System("S1", cfg)
    g = system.gfm
    rng = np.random.default_rng(1)
    x = system.x0 + 0.02 * rng.standard_normal((4, system.n_states))
    mp = np.full((4, system.n_gfm), 0.013)
    Y = system.network_at(None, 0.0)
    dx = system.derivatives(x, Y, mp)
    net = system.network(x, Y)
    _, xg = system.split(x)
    _, dg = system.split(dx)
    Pf, Qf, Vf, xv = xg[:, 1], xg[:, 2], xg[:, 3], xg[:, 4]
    P, Q, V = net["P"], net["Q"], net["Vt"]
    # The paper's states as functions of REGFM_A1's.
    omega = 1 + mp * (g.Pset - Pf)
    Ve = g.Vset + 0.04 * (g.Qset - Qf) - Vf
    # (2a): δ' = ω - ω0 (in rad/s)
    assert np.allclose(dg[:, 0], OMEGA_B * (omega - 1))
    # (2b): ω' = (ω0 - ω + mp (Pset - P)) / τ
    assert np.allclose(-mp * dg[:, 1], (1 - omega + mp * (g.Pset - P)) / tau)
    # (2c): Ve' = (Vset - V - Ve + mq (Qset - Q)) / τ
    dVe = -0.04 * dg[:, 2] - dg[:, 3]
    assert np.allclose(dVe, (g.Vset - V - Ve + 0.04 * (g.Qset - Q)) / tau)
    # (2d): E' = kpv Ve' + kiv Ve, with E = kpv Ve + xv
    assert np.allclose(kpv * dVe + dg[:, 4], kpv * dVe + 8.0 * Ve)
    assert np.allclose(net["E"], kpv * Ve + xv)


def test_pmax_limiter_adds_loop_gain_above_pmax():
    system = System("S1")
    x = system.x0[None].copy()
    _, xg = system.split(x)
    xg[:, 1] = system.gfm.p.Pmax + 0.1  # measured power above Pmax, integrator at 0
    mp = 0.011
    dw = system.gfm_omega(x, mp)
    expected = mp * (system.gfm.Pset - xg[:, 1]) + system.gfm.p.kppmax * (-0.1)
    assert np.allclose(dw, expected)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"mp": 0.0}, "mp"),
        ({"mp": float("nan")}, "mp"),
        ({"TPf": -0.01}, "TPf"),
        ({"Pmin": 1.2}, "Pmin"),
        ({"Imax": 0.0}, "Imax"),
        ({"p_delay": 0.0, "p_avg_cycles": None}, r"p_delay must be a finite delay in \(0, 0.025\]"),
        ({"p_delay": -0.01, "p_avg_cycles": None}, "p_delay"),
        ({"p_delay": float("nan"), "p_avg_cycles": None}, "p_delay"),
        ({"p_delay": float("inf"), "p_avg_cycles": None}, "p_delay"),
        ({"p_delay": 0.1, "p_avg_cycles": None}, "p_delay"),
        ({"p_avg_cycles": 0}, r"p_avg_cycles must be an integer number of cycles in \[1, 3\]"),
        ({"p_avg_cycles": -2}, "p_avg_cycles"),
        ({"p_avg_cycles": 1.5}, "p_avg_cycles"),
        ({"p_avg_cycles": True}, "p_avg_cycles"),
        ({"p_avg_cycles": 4}, "p_avg_cycles"),
        ({"p_avg_cycles": 1, "p_delay": 0.005}, "not both"),
        ({"p_pade_order": 2}, r"p_pade_order must be 0 \(\[0/1\]\) or 1"),
    ],
)
def test_bad_gfm_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        REGFMA1Params(**kwargs)


def test_bad_config_values():
    with pytest.raises(ValueError, match="inertia_scale"):
        ModelConfig(inertia_scale=0.0)
    with pytest.raises(ValueError, match="rating_factor"):
        GFMSizing(rating_factor=-1)
    with pytest.raises(ValueError, match="preset"):
        preset("nope")


def test_dispatch_above_pmax_is_refused():
    with pytest.raises(ValueError, match="sizing.dispatch=1.1 must be below gfm.Pmax=1.0"):
        ModelConfig(sizing=GFMSizing(dispatch=1.1))  # refused at construction, before any system is built


def test_config_replace_routes_fields():
    cfg = ModelConfig().replace(Xe=0.1, inertia_scale=0.5)
    assert cfg.gfm.Xe == 0.1 and cfg.inertia_scale == 0.5
    assert preset("bare").gfm.p_limiter is False


@pytest.mark.parametrize("cycles, delay, order", [(1, 1 / 120, 0), (2, 1 / 60, 0), (None, 0.004, 0), (1, 1 / 120, 1)])
def test_p_measurement_delay_is_a_pade_block_ahead_of_tpf(cycles, delay, order):
    """The delay's Padé approximant d + (1 - d)/(1 + s Tz), read off the Jacobian at
    equilibrium: [0/1] is xpm' = (P - xpm)/τ with the TPf filter fed with xpm; [1/1] has
    Tz = τ/2 and feeds the filter with 2 xpm - P."""
    from gfm_env.devices import GFM_STATES
    from gfm_env.linear import jacobian

    cfg = ModelConfig().replace(p_avg_cycles=cycles, p_delay=None if cycles else delay, p_pade_order=order)
    tz, gain = (delay, 1.0) if order == 0 else (delay / 2, 2.0)
    assert cfg.gfm.p_measurement_delay == pytest.approx(delay)
    system = System("S1", cfg)
    A = jacobian(system, 0.011)
    xpm = np.arange(system.n_states)[system.layout.block("gfm", "xpm")]
    pf = np.arange(system.n_states)[system.layout.block("gfm", "Pf")]
    assert np.allclose(np.diag(A[np.ix_(xpm, xpm)]), -1 / tz, rtol=1e-6)
    assert np.allclose(np.diag(A[np.ix_(pf, xpm)]), gain / cfg.gfm.TPf, rtol=1e-6)
    assert np.array_equal(system.x0[xpm], system.gfm.Pset)  # starts at the measured P0 (inverter base)
    # Without the delay xpm is inert and the filter reads P directly.
    bare = System("S1", cfg.replace(p_avg_cycles=None, p_delay=None))
    A0 = jacobian(bare, 0.011)
    assert np.all(A0[xpm] == 0) and np.all(A0[np.ix_(pf, xpm)] == 0)
    assert len(GFM_STATES) == 10
