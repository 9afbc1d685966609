"""Every shipped grid against ANDES 2.0.0 (slow): the power flow and the COI speed of a load step
and of a line trip, our engine against ANDES's step-converged (Richardson) result.

As in the 68-bus cross-check of the design notes: GFMs inert (rated 1e-9 of their bus load),
classical machines on both sides (the grid written with ``classical=True``: GENCLS, X'd as
ZSORCE, H and D unscaled), constant-impedance loads (ANDES's p2z and q2z). ANDES regularises
each branch by 1e-8 in r and x (:data:`andes_oracle.ANDES_OFFSET`); our case gets the same
offsets here, so what is compared is the solution, not that regularisation (without it the
power flows differ by 2e-6 in angle on the 68-bus, ANDES's offset over the lines' x).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gfm_env.grid import GRIDS, get_grid
from gfm_env.parameters import GFMSizing, ModelConfig
from gfm_env.scenarios import Disturbance, LineTrip, LoadChange
from gfm_env.simulator import System, simulate

#: The targets of the issue: power flow |V| and angle, COI speed [pu].
PF_TOL, COI_TOL = 1e-8, 1e-6
#: ANDES's step (and half of it, for the Richardson extrapolation) [s].
STEP = 1 / 240
INERT = ModelConfig(sizing=GFMSizing(rating_factor=1e-9), inertia_scale=1.0, damping_scale=1.0)


def _events(grid):
    """A 10 % load step at the first GFM bus and the trip of the line out in S2 (else the
    first trippable line), both at 1 s."""
    bus = grid.gfm_buses[0]
    branch = grid.topologies.get("S2", (grid.trippable[0],))[0]
    return bus, branch, {"load": Disturbance(loads=(LoadChange(0.1, buses=(bus,), t_on=1.0),)),
                         "trip": Disturbance(trips=(LineTrip(branch, t=1.0),))}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(GRIDS))
def test_power_flow_and_coi_speed_agree_with_andes(name, tmp_path):
    pytest.importorskip("andes")
    from andes_oracle import coi_response, with_andes_offsets

    grid = get_grid(name)
    raw, dyr = grid.to_psse(tmp_path / f"{name}.raw", tmp_path / f"{name}.dyr", gfms=False, classical=True)
    ours = System("S1", INERT, with_andes_offsets(grid))
    c = grid.case
    bus, branch, events = _events(grid)
    row = c.bus_index[bus]
    V0 = abs(ours.pf.V[row])
    f, t = (int(v) for v in branch.split("#")[0].split("-"))
    andes_events = {"load": {"load": (bus, 0.1 * c.p_load[row] / V0 ** 2, -0.1 * c.q_load[row] / V0 ** 2, 1.0)},
                    "trip": {"trip": (f, t, 1.0)}}
    for key, event in events.items():
        t_a, coi_a, V_a, a_a = coi_response(raw, dyr, andes_events[key], h=STEP)
        np.testing.assert_allclose(V_a, np.abs(ours.pf.V), rtol=0, atol=PF_TOL)
        angle = np.angle(ours.pf.V)
        np.testing.assert_allclose(a_a - a_a[0], angle - angle[0], rtol=0, atol=PF_TOL)
        tr = simulate(ours, event, 0.011, t_end=10.0, dt_out=STEP, rtol=1e-10, atol=1e-12)  # on ANDES's grid
        err = np.max(np.abs(coi_a - np.interp(t_a, tr.t, tr.dw_coi[0])))
        pf = max(np.max(np.abs(V_a - np.abs(ours.pf.V))), np.max(np.abs(a_a - a_a[0] - angle + angle[0])))
        # docs/grids.md quotes these (pytest -s -m slow tests/test_andes.py)
        print(f"{name} {key}: power flow {pf:.1e}, COI speed {err:.1e} pu against ANDES")
        assert err <= COI_TOL, f"{name} {key}: COI speed differs from ANDES by {err:.2e} pu"
        assert np.max(np.abs(tr.dw_coi[0])) > 100 * COI_TOL  # the event moves the COI: the check has teeth


#: The detailed machines' targets against ANDES (issue "Detailed machines"): COI speed and
#: terminal voltages [pu], the samples at the switching instant aside.
DETAILED_COI_TOL, DETAILED_V_TOL = 1e-4, 1e-3


ROOT = Path(__file__).resolve().parents[1]
KUNDUR_DETAILED = {"GENROU + SEXS + TGOV1": (ROOT / "gfm_env" / "grids" / "kundur" / "kundur.raw",
                                             ROOT / "gfm_env" / "grids" / "kundur" / "kundur.dyr"),
                   "GENROU + IEEET1 + TGOV1": (ROOT / "tests" / "data" / "psse" / "kundur_rlgc_v30.raw",
                                               ROOT / "tests" / "data" / "psse" / "kundur_rlgc_full_tgov1.dyr")}


@pytest.mark.slow
@pytest.mark.parametrize("models", sorted(KUNDUR_DETAILED))
def test_detailed_machines_agree_with_andes_on_kundur(models, tmp_path):
    """Kundur with GENROU + SEXS + TGOV1 (the shipped grid) or GENROU + IEEET1 + TGOV1 (RLGC's
    full DYR) on all four machines, every model in ANDES too; the trip of one 7-8 circuit at
    1 s: our reference integrator (the engine's equations) in ANDES's swing convention against
    ANDES's Richardson-combined trapezoid (h = 1/240, 1/480). Measured (SEXS): COI speed 3.1e-7
    pu (ANDES's own step error 3.0e-7), |V| 1.1e-5 pu; in PSS/E's convention (our default) the
    COI differs by 4.4e-4 pu: the conventions, not the models, differ (docs/detailed.md)."""
    pytest.importorskip("andes")
    from andes_oracle import load

    from gfm_env.detailed import DetailedCase
    from gfm_env.psse import read_raw, write_raw

    raw, dyr = KUNDUR_DETAILED[models]
    if read_raw(raw).version < 33:  # ANDES 2.0.0 misreads the v30 generator records: both read our v33 copy
        raw = write_raw(read_raw(raw), tmp_path / "kundur.raw")
    runs = []
    for h in (STEP, STEP / 2):
        ss = load(raw, dyr, setup=False, **{"TDS.tstep": h, "TDS.fixt": 1, "TDS.shrinkt": 0, "TDS.tf": 10.0,
                                           "TDS.no_tqdm": 1, "TDS.criteria": 0, "TDS.tol": 1e-12, "PFlow.tol": 1e-13})
        line = next(i for i, a, b in zip(ss.Line.idx.v, ss.Line.bus1.v, ss.Line.bus2.v) if {a, b} == {7, 8})
        ss.add("Toggle", {"model": "Line", "dev": line, "t": 1.0})
        ss.setup()
        ss.PFlow.run()
        ss.TDS.run()
        M = ss.GENROU.M.v
        runs.append((np.array(ss.dae.ts.t), np.array(ss.dae.ts.x[:, ss.GENROU.omega.a]) @ M / M.sum() - 1.0,
                     np.array(ss.dae.ts.y[:, ss.Bus.v.a])))
    (t1, c1, v1), (t2, c2, v2) = runs
    coi_andes = (4 * np.interp(t1, t2, c2) - c1) / 3
    v_andes = (4 * np.stack([np.interp(t1, t2, v2[:, j]) for j in range(v2.shape[1])], axis=1) - v1) / 3
    keep = np.abs(t1 - 1.0) > STEP + 1e-9  # the switching instant: two values on either grid, one sample
    for swing, expect_close in (("andes", True), ("psse", False)):
        case = DetailedCase(raw, dyr, swing=swing)
        run = case.simulate(10.0, [(1.0, [case.branch(7, 8, "1")])], dt=STEP, rtol=1e-10, atol=1e-12)
        weight = np.array([u.machine.values["H"] * u.mbase for u in case.units])
        coi = np.interp(t1, run["t"], run["omega"] @ weight / weight.sum() - 1.0)
        v = np.stack([np.interp(t1, run["t"], np.abs(run["v"][:, j])) for j in range(v_andes.shape[1])], axis=1)
        err_coi, err_v = np.max(np.abs(coi - coi_andes)[keep]), np.max(np.abs(v - v_andes)[keep])
        print(f"kundur {models}, swing {swing}: COI speed {err_coi:.1e}, |V| {err_v:.1e} pu against ANDES")
        if expect_close:
            assert err_coi <= DETAILED_COI_TOL and err_v <= DETAILED_V_TOL, (err_coi, err_v)
            assert np.max(np.abs(coi_andes)) > 10 * DETAILED_COI_TOL  # the trip moves the COI (5.5e-3 pu)
        else:
            assert err_coi > DETAILED_COI_TOL  # PSS/E's convention is measurably another model


@pytest.mark.slow
def test_detailed_machines_agree_with_andes_on_the_39_bus(tmp_path):
    """RLGC's 39-bus as its DYR is: GENROU x9 (saturated), GENCLS, IEEET1 x9, TGOV1 x3, IEEEG1
    x3, IEESGO x2, GAST; line 16-17 tripped at 1 s, in ANDES's swing convention. ANDES 2.0.0
    reads IEEEG1's valve-rate limits UO, UC and IEESGO's droop gain K1 on the system base (they
    carry no ``power=True``), PSS/E and we on the machine base: ANDES gets them rescaled.
    Measured: COI speed 3.4e-8 pu, |V| 2.5e-6 pu (1.6e-4 and 1.3e-3 without the rescaling)."""
    pytest.importorskip("andes")
    import dataclasses

    from andes_oracle import load

    from gfm_env.detailed import DetailedCase
    from gfm_env.psse import read_dyr, read_raw, write_dyr, write_raw

    data = ROOT / "tests" / "data" / "psse"
    raw = write_raw(read_raw(data / "ieee39_rlgc_v30.raw"), tmp_path / "ieee39.raw")  # ANDES misreads v30 machines
    records = read_dyr(data / "ieee39_rlgc.dyr")
    dyr = data / "ieee39_rlgc.dyr"
    mbase = {g.bus: g.mbase for g in read_raw(raw).generators}

    def system_base(r):  # ANDES's reading: these fields on the system base
        fields = {"IEEEG1": (6, 7), "IEESGO": (6,)}.get(r.model, ())
        return dataclasses.replace(r, params=tuple(v * mbase[r.bus] / 100.0 if k in fields else v
                                                   for k, v in enumerate(r.params)))

    rescaled = [system_base(r) for r in records]
    andes_dyr = write_dyr(rescaled, tmp_path / "ieee39_andes.dyr")
    runs = []
    for h in (STEP, STEP / 2):
        ss = load(raw, andes_dyr, setup=False, **{"TDS.tstep": h, "TDS.fixt": 1, "TDS.shrinkt": 0, "TDS.tf": 10.0,
                                                 "TDS.no_tqdm": 1, "TDS.criteria": 0, "TDS.tol": 1e-12,
                                                 "PFlow.tol": 1e-13})
        line = next(i for i, a, b in zip(ss.Line.idx.v, ss.Line.bus1.v, ss.Line.bus2.v) if {a, b} == {16, 17})
        ss.add("Toggle", {"model": "Line", "dev": line, "t": 1.0})
        ss.setup()
        ss.PFlow.run()
        ss.TDS.run()
        x = np.array(ss.dae.ts.x)
        omega = np.concatenate([x[:, ss.GENROU.omega.a], x[:, ss.GENCLS.omega.a]], axis=1)
        M = np.concatenate([ss.GENROU.M.v, ss.GENCLS.M.v])
        runs.append((np.array(ss.dae.ts.t), omega @ M / M.sum() - 1.0, np.array(ss.dae.ts.y[:, ss.Bus.v.a])))
    (t1, c1, v1), (t2, c2, v2) = runs
    coi_andes = (4 * np.interp(t1, t2, c2) - c1) / 3
    v_andes = (4 * np.stack([np.interp(t1, t2, v2[:, j]) for j in range(v2.shape[1])], axis=1) - v1) / 3
    keep = np.abs(t1 - 1.0) > STEP + 1e-9
    case = DetailedCase(raw, dyr, swing="andes")
    assert sorted({u.governor.MODEL for u in case.units if u.governor}) == ["GAST", "IEEEG1", "IEESGO", "TGOV1"]
    run = case.simulate(10.0, [(1.0, [case.branch(16, 17)])], dt=STEP, rtol=1e-10, atol=1e-12)
    weight = np.array([u.machine.values["H"] * u.mbase for u in case.units])
    coi = np.interp(t1, run["t"], run["omega"] @ weight / weight.sum() - 1.0)
    v = np.stack([np.interp(t1, run["t"], np.abs(run["v"][:, j])) for j in range(v_andes.shape[1])], axis=1)
    err_coi, err_v = np.max(np.abs(coi - coi_andes)[keep]), np.max(np.abs(v - v_andes)[keep])
    print(f"ieee39 detailed: COI speed {err_coi:.1e}, |V| {err_v:.1e} pu against ANDES")
    assert err_coi <= DETAILED_COI_TOL and err_v <= DETAILED_V_TOL, (err_coi, err_v)
    assert np.max(np.abs(coi_andes)) > 2 * DETAILED_COI_TOL  # the trip moves the COI (7e-4 pu)
