"""Detailed machines and controls against PSS/E's own traces (``tests/data/psse/golden``).

One test per golden folder: its RAW + DYR simulated by :class:`gfm_env.detailed.DetailedCase`,
its event (a line trip at t = 1 s), compared with the CSV PSS/E wrote. Each bound is ours,
set a little above what we measured (``docs/detailed.md``), beside the tolerance
PowerSimulationsDynamics.jl tests the same traces to. The sample at the trip itself is
left out: PSS/E writes the algebraic outputs of its step after the switch one step late.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest

from gfm_env import machines as m
from gfm_env.detailed import DetailedCase
from gfm_env.psse import PsseError

GOLDEN = Path(__file__).parent / "data" / "psse" / "golden"
T_EVENT = 1.0
#: ESST1A as PowerSimulationsDynamics' test_case55 sets it (UEL = 1, VOS = 1, then its numbers).
ESST1A_RECORD = ("2 'ESST1A' 1 1 1 0.01 5.0 -5.0 14.1421356237310 20.0 14.1421356237310 20.0 200.0 0.1 6.3 2.1 "
                 "6.0 0.0 0.5 0.01 0.01 0.01 2.8 /")


def vmag(bus):
    return lambda c, r: np.abs(r["v"][:, c.case.bus_index[bus]])


def angle(k):
    return lambda c, r: r["delta"][:, k]


def speed_dev(k):
    return lambda c, r: r["omega"][:, k] - 1.0


def efd(k):
    return lambda c, r: r["efd"][:, k]


def flow(a, b, part):
    return lambda c, r: getattr(c.flow(r["v"], a, b), part) / c.sbase  # pu on the system base


def deg(col):
    return lambda ref: np.radians(ref[:, col])


def col(k, scale=1.0):
    return lambda ref: ref[:, k] * scale


# folder, raw, dyr, csv, tripped line, [(what, ours, PSS/E's, our bound, PowerSimulationsDynamics' tolerance)]
CASES = {
    "Test01 GENCLS": ("Test01", "OMIB.raw", "OMIB.dyr", "Test01_delta.csv", (101, 102),
                      [("delta", angle(1), deg(1), 2e-3, 2e-3)]),
    "GENROU": ("GENROU", "ThreeBusMulti.raw", "ThreeBus_GENROU.dyr", "TEST_GENROU.csv", (101, 102),
               [("delta", angle(1), deg(1), 3e-4, 0.1)]),
    "GENROU no saturation": ("GENROU", "ThreeBusMulti.raw", "ThreeBus_GENROU_NO_SAT.dyr", "TEST_GENROU_NO_SAT.csv",
                             (101, 102), [("delta", angle(1), deg(1), 3e-4, 0.1)]),
    "GENROU high saturation": ("GENROU", "ThreeBusMulti.raw", "ThreeBus_GENROU_HIGH_SAT.dyr",
                               "TEST_GENROU_HIGH_SAT.csv", (101, 102), [("delta", angle(1), deg(1), 3e-4, 0.1)]),
    "GENROE": ("GENROE", "ThreeBusMulti.raw", "ThreeBus_GENROE.dyr", "TEST_GENROE.csv", (101, 102),
               [("delta", angle(1), deg(1), 3e-4, 0.1)]),
    "GENROE high saturation": ("GENROE", "ThreeBusMulti.raw", "ThreeBus_GENROE_HIGH_SAT.dyr",
                               "TEST_GENROE_HIGH_SAT.csv", (101, 102), [("delta", angle(1), deg(1), 3e-4, 0.1)]),
    "GENSAL": ("GENSAL", "ThreeBusMulti.raw", "ThreeBus_GENSAL.dyr", "TEST_GENSAL.csv", (101, 102),
               [("delta", angle(1), deg(1), 3e-4, 0.1)]),
    "SEXS": ("SEXS", "ThreeBusMulti.raw", "ThreeBus_SEXS.dyr", "SEXS_RESULTS.csv", (101, 102),
             [("V", vmag(102), col(1), 1e-3, 1e-2), ("P 101-103", flow(101, 103, "real"), col(2, 0.01), 2e-3, 1e-2),
              ("Q 101-103", flow(101, 103, "imag"), col(3, 0.01), 2e-3, 1e-2),
              ("P 103-101", flow(103, 101, "real"), col(4, 0.01), 2e-3, 1e-2),
              ("Q 103-101", flow(103, 101, "imag"), col(5, 0.01), 2e-3, 1e-2), ("Efd", efd(1), col(6), 2e-3, None)]),
    "SEXS without TE": ("SEXS", "ThreeBusMulti.raw", "ThreeBus_SEXS_noTE.dyr", "SEXS_RESULTS_NoTE.csv", (101, 102),
                        [("V", vmag(102), col(1), 1e-3, 1e-2), ("Efd", efd(1), col(6), 1e-2, None)]),
    "IEEEST": ("IEEEST", "ThreeBusMulti.raw", "ThreeBus_IEEEST.dyr", "IEEEST_SEXS_RESULTS_NOFILT.csv", (101, 102),
               [("Efd", efd(1), col(1), 1e-3, 1e-2), ("V", vmag(102), col(2), 1e-3, 1e-2)]),
    "IEEEST with filter": ("IEEEST", "ThreeBusMulti.raw", "ThreeBus_IEEEST_with_filter.dyr",
                           "IEEEST_SEXS_RESULTS_FILT.csv", (101, 102),
                           [("Efd", efd(1), col(1), 1e-3, 1e-2), ("V", vmag(102), col(2), 1e-3, 1e-2)]),
    "TGOV1 (with ESAC1A)": ("TGOV1", "ThreeBusMulti.raw", "ThreeBus_TGOV1.dyr", "TEST_TGOV1.csv", (101, 102),
                            [("delta", angle(1), deg(1), 1e-3, 1e-2), ("Efd", efd(1), col(2), 1e-2, None)]),
    "HYGOV": ("HYGOV", "ThreeBusMulti.raw", "ThreeBus_HYGOV.dyr", "HYGOV_RESULTS.csv", (101, 102),
              [("Vt", vmag(102), col(1), 1e-3, 1e-3), ("delta", angle(1), deg(2), 1e-3, 1e-2),
               ("domega", speed_dev(1), col(3), 1e-5, 1e-3)]),
    "EXST1": ("EXST1", "TVC_System_32.raw", "TVC_System.dyr", "results_PSSe.csv", (1, 4),
              [*[(f"V{b}", vmag(b), col(b), 1e-3, 1e-3) for b in (1, 2, 3, 4)],
               ("domega", speed_dev(1), col(5), 2e-4, 1e-3), ("Efd", efd(1), col(6), 5e-2, None)]),
    "ESST1A": ("ESST1A", "TVC_System_32.raw", None, "results_PSSe.csv", (1, 4),
               [("V2", vmag(2), col(1), 1e-3, 1e-3), ("V3", vmag(3), col(2), 1e-3, 1e-3),
                ("omega", lambda c, r: r["omega"][:, 1], col(3), 2e-4, 1e-3), ("Efd", efd(1), col(4), 3e-2, 5e-2)]),
}


def esst1a_dyr(tmp: Path) -> Path:
    """The ESST1A folder's DYR with its EXST1 record replaced by PowerSimulationsDynamics' ESST1A."""
    lines = (GOLDEN / "ESST1A" / "TVC_System.dyr").read_text().splitlines()
    path = tmp / "TVC_System_ESST1A.dyr"
    path.write_text("\n".join(ESST1A_RECORD if "'EXST1'" in ln else ln for ln in lines) + "\n")
    return path


def load(name: str, tmp: Path) -> tuple[DetailedCase, tuple[int, int]]:
    folder, raw, dyr, _, line, _ = CASES[name]
    dyr_path = GOLDEN / folder / dyr if dyr else esst1a_dyr(tmp)
    return DetailedCase(GOLDEN / folder / raw, dyr_path), line


def errors(name: str, case: DetailedCase, run: dict) -> dict[str, float]:
    folder, _, _, csv, _, checks = CASES[name]
    ref = np.loadtxt(GOLDEN / folder / csv, delimiter=",")
    keep = ~((run["t"] >= T_EVENT) & (run["t"] < T_EVENT + 0.0075))  # PSS/E's step after the trip
    out = {}
    for what, ours, theirs, _, _ in checks:
        want = np.interp(run["t"], ref[:, 0], theirs(ref))
        out[what] = float(np.max(np.abs(ours(case, run) - want)[keep]))
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_the_golden_trace_is_matched(name, tmp_path):
    case, (a, b) = load(name, tmp_path)
    run = case.simulate(20.0, [(T_EVENT, [case.branch(a, b)])])
    got = errors(name, case, run)
    for what, _, _, bound, theirs in CASES[name][5]:
        assert got[what] <= bound, (name, what, got[what], bound)
        if theirs is not None:
            assert bound <= theirs  # our bound is never looser than PowerSimulationsDynamics'


@pytest.mark.parametrize("name", ["GENROU high saturation", "TGOV1 (with ESAC1A)", "HYGOV", "EXST1", "ESST1A",
                                  "IEEEST with filter"])
def test_the_initial_state_is_stationary(name, tmp_path):
    """From the power flow, every machine and control starts at rest (dx/dt at round-off),
    and its angles, speeds, voltages and field voltages stay there to the integrator's
    tolerance (a regulator's internal state moves by its gain times that: KA = 200)."""
    case, _ = load(name, tmp_path)
    assert np.max(np.abs(case.rhs(0.0, case.x0))) < 1e-12
    run = case.simulate(5.0, rtol=1e-11, atol=1e-13)  # states near 0 (a regulator lag times KA = 200) need atol
    for key in ("delta", "omega", "v", "efd", "pm"):
        assert np.max(np.abs(run[key] - run[key][0])) < 1e-8, key


def test_kundurs_full_dyr_with_ieeet1_is_at_rest():
    """RLGC's Kundur DYR: GENROU + IEEET1 (saturated exciters) + TGOV1 on all four machines."""
    data = Path(__file__).parent / "data" / "psse"
    case = DetailedCase(data / "kundur_rlgc_v30.raw", data / "kundur_rlgc_full_tgov1.dyr")
    assert [u.exciter.MODEL for u in case.units] == ["IEEET1"] * 4
    assert np.max(np.abs(case.rhs(0.0, case.x0))) < 1e-12


def test_the_39_bus_full_dyr_is_at_rest():
    """RLGC's 39-bus DYR, every record modelled: GENROU x9 (saturated), GENCLS, IEEET1 x9 and the
    governors TGOV1 x3, IEEEG1 x3, IEESGO x2, GAST."""
    data = Path(__file__).parent / "data" / "psse"
    case = DetailedCase(data / "ieee39_rlgc_v30.raw", data / "ieee39_rlgc.dyr", strict=True)
    assert sorted({u.governor.MODEL for u in case.units if u.governor}) == ["GAST", "IEEEG1", "IEESGO", "TGOV1"]
    assert np.max(np.abs(case.rhs(0.0, case.x0))) < 1e-8


def test_the_result_converges_as_the_tolerance_tightens(tmp_path):
    case, (a, b) = load("TGOV1 (with ESAC1A)", tmp_path)
    event = [(T_EVENT, [case.branch(a, b)])]
    coarse = case.simulate(10.0, event, rtol=1e-7, atol=1e-8)
    fine = case.simulate(10.0, event, rtol=1e-11, atol=1e-12)
    assert np.max(np.abs(coarse["delta"] - fine["delta"])) < 1e-5
    assert np.max(np.abs(np.abs(coarse["v"]) - np.abs(fine["v"]))) < 1e-5


def test_pssEs_own_step_accounts_for_the_classical_machines_error(tmp_path):
    """Test01's GENCLS is 1.1e-3 rad from PSS/E at a converged step, and 1.4e-4 rad when our
    model runs with PSS/E's method and step (modified Euler, half a cycle): the rest is
    PSS/E's own step error, not the model."""
    case, (a, b) = load("Test01 GENCLS", tmp_path)
    event = [(T_EVENT, [case.branch(a, b)])]
    converged = errors("Test01 GENCLS", case, case.simulate(20.0, event))["delta"]
    pss_e = errors("Test01 GENCLS", case, case.simulate(20.0, event, method="psse", dt=1 / 120))["delta"]
    assert pss_e < 3e-4 < converged


def _write(tmp: Path, record: str) -> Path:
    path = tmp / "case.dyr"
    path.write_text("101 'GENCLS' 1 0.0 0.0 /\n" + record + "\n")
    return path


GENROU_OK = "102 'GENROU' 1 8.0 0.03 0.4 0.05 6.175 0.05 1.8 1.7 0.3 0.55 0.25 0.2 0.1 0.8 /"


@pytest.mark.parametrize("record, words", [
    ("102 'GENROU' 1 8.0 0.03 0.4 0.05 6.175 0.05 1.8 1.7 0.3 /", ["GENROU", "needs 14", "line 2"]),
    ("102 'GENROU' 1 8.0 0.0 0.4 0.05 6.175 0.05 1.8 1.7 0.3 0.55 0.25 0.2 0.1 0.8 /", ["T''do must be > 0"]),
    ("102 'GENROU' 1 8.0 0.03 0.4 0.05 6.175 0.05 1.8 1.7 0.3 0.55 0.25 0.2 0.5 0.3 /", ["not increasing", "S(1.0)"]),
    ("102 'GENROU' 1 8.0 0.03 0.4 0.05 6.175 0.05 1.8 1.7 0.2 0.55 0.25 0.2 0.1 0.8 /", ["reactances", "X'd = 0.2"]),
    (GENROU_OK + "\n102 'TGOV1' 1 0.05 0.0 1.2 0.1 0.3 0.8 0 /", ["TGOV1 field T1 must be > 0"]),
    (GENROU_OK + "\n102 'SEXS' 1 0.4 5.0 20.0 1.0 50.0 -50.0 /", ["EMAX = -50.0 < EMIN = 50.0"]),
    (GENROU_OK + "\n102 'ESAC1A' 1 0.01 0.1 0 200 0.05 7 -7 1.333 0.02 0.8 0 0 1 0 0 0 0 -10 10 /",
     ["ESAC1A limits VRMAX = -10.0 < VRMIN = 10.0"]),
    (GENROU_OK + "\n102 'IEEEST' 1 1 0 0 0 0 0 0 0 0 0 0 0.02 1.65 0 100 0.1 -0.1 0 0 /",
     ["IEEEST field T6 must be > 0"]),
    (GENROU_OK + "\n102 'IEEET1' 1 0 5 0.02 5.2 -4.16 0 0.83 0.0754 1.246 0 2.8 0.041 3.8 0.368 /",
     ["IEEET1 field KE = 0", "give KE"]),
    (GENROU_OK + "\n102 'IEEEG1' 1 0 0 20 0 0 0.1 0.1 -0.5 10 0.4 0.32 0.27 0.1 10 0 0 0.13 0.25 0 0.12 0.38 0 /",
     ["IEEEG1 low-pressure fractions", "second machine"]),
    (GENROU_OK + "\n102 'IEEEG1' 1 0 0 20 0 0 0.1 -0.5 0.1 10 0.4 0.32 0.27 0 10 0 0 0.13 0.25 0 0.12 0.48 0 /",
     ["IEEEG1 limits UO = -0.5 < UC = 0.1"]),
])
def test_a_bad_record_is_named_with_its_field(record, words, tmp_path):
    dyr = _write(tmp_path, record)
    with pytest.raises((m.ModelError, PsseError)) as err:
        DetailedCase(GOLDEN / "GENROU" / "ThreeBusMulti.raw", dyr)
    assert str(dyr) in str(err.value) and all(w in str(err.value) for w in words), str(err.value)


def test_an_unmodelled_record_is_named_and_strict_refuses_it(tmp_path, caplog):
    dyr = _write(tmp_path, GENROU_OK + "\n102 'ESST4B' 1 0.02 3 0.3 3 1 -1 1 1 0 1 -1 0 0.3 1 0 0.1 1 0 /")
    with caplog.at_level(logging.WARNING, logger="gfm_env.detailed"):
        case = DetailedCase(GOLDEN / "GENROU" / "ThreeBusMulti.raw", dyr)
    assert case.units[1].exciter is None and "line 3: ESST4B" in caplog.text and "ignored" in caplog.text
    with pytest.raises(PsseError, match="ESST4B at bus 102"):
        DetailedCase(GOLDEN / "GENROU" / "ThreeBusMulti.raw", dyr, strict=True)


def test_quadratic_saturation_goes_through_both_points():
    a, b = m.quadratic_saturation(0.1, 0.8)
    assert math.isclose(m.saturation(1.0, a, b), 0.1, rel_tol=1e-12)
    assert math.isclose(m.saturation(1.2, a, b), 0.8, rel_tol=1e-12)
    assert m.saturation(a * 0.99, a, b) == 0.0
    assert m.quadratic_saturation(0.0, 1.0) == (0.0, 0.0)  # S(1.0) = 0: PSS/E's "no saturation"


# DC4B as the Task-Force 68-bus DYR sets it (after its two flags)
DC4B_68 = (1, 1, 0.01, 200, 50, 50, 0.01, 10, -10, 1, 0.02, 1, 0.785, 0.03, 1, -10, 3.9267, 0.07, 5.2356, 0.91)


def test_dc4b_follows_its_block_diagram_with_its_limits_acting():
    """DC4B is not in ANDES and has no golden trace: driven by a terminal-voltage dip deep
    enough to put its regulator on both limits, it must follow an independent SciPy
    integration of IEEE 421.5's DC4B diagram written here from the standard (Radau, its own
    states), not from :mod:`gfm_env.machines`."""
    from scipy.integrate import solve_ivp

    dc = m.DC4B.from_dyr(DC4B_68, "test")
    x0, p = dc.init(2.0, 1.0)

    def vt(t):
        return 1.0 - 0.3 * (0.5 <= t < 2.0) + 0.1 * (t >= 2.0)

    def ours(t, x):
        dx = np.zeros(6)
        m.dc4b_derivatives(x, p, vt(t), 0.0, dx)
        return dx

    v = dc.values
    a, b = m.quadratic_saturation(v["SE(E1)"], v["SE(E2)"], "", "DC4B", v["E1"], v["E2"])

    def standard(t, y):  # y: transducer, integral, derivative lag, regulator, field voltage, feedback lag
        vm, integral, dlag, vr, efd, flag = y
        feedback = v["KF"] / v["TF"] * (efd - flag)
        e = vt(0) - vm - feedback  # the reference holds the initial voltage
        derivative = v["KD"] / v["TD"] * (e - dlag)
        u = v["KP"] * e + integral + derivative
        dvr = (v["KA"] * u - vr) / v["TA"]
        if (vr >= v["VRMAX"] and dvr > 0) or (vr <= v["VRMIN"] and dvr < 0):
            dvr = 0.0
        se = b * (efd - a) ** 2 / efd if efd > a else 0.0
        return [(vt(t) - vm) / v["TR"], v["KI"] * e, (e - dlag) / v["TD"], dvr,
                (min(max(vr, v["VRMIN"]), v["VRMAX"]) - (v["KE"] + se) * efd) / v["TE"], (efd - flag) / v["TF"]]

    t = np.linspace(0.0, 4.0, 801)
    kw = dict(t_eval=t, rtol=1e-10, atol=1e-12, max_step=0.002)
    got = solve_ivp(ours, (0.0, 4.0), x0, method="DOP853", **kw)
    want = solve_ivp(standard, (0.0, 4.0), x0, method="Radau", **kw)
    assert want.y[3].max() >= v["VRMAX"] - 1e-9 and want.y[3].min() <= v["VRMIN"] + 1e-9  # both limits act
    assert np.max(np.abs(got.y[4] - want.y[4])) < 1e-5  # the field voltage
    assert np.max(np.abs(got.y[0] - x0[0] - (want.y[0] - x0[0]))) < 1e-8


def test_the_task_force_68_bus_runs_with_its_own_dyr():
    """GENROU x16, DC4B x11, SEXS, IEEEST x12, from the DYR PNNL distributes: at rest from its
    power flow, and a line trip runs."""
    root = Path(__file__).resolve().parents[1] / "gfm_env" / "grids" / "ieee68_tf"
    case = DetailedCase(root / "ieee68_tf.raw", root / "ieee68_tf.dyr")
    kinds = [(u.machine.MODEL, u.exciter and u.exciter.MODEL, u.stabiliser and u.stabiliser.MODEL)
             for u in case.units]
    assert len(kinds) == 16 and sum(k[1] == "DC4B" for k in kinds) == 11 and sum(k[2] == "IEEEST" for k in kinds) == 12
    assert np.max(np.abs(case.rhs(0.0, case.x0))) < 1e-11
    run = case.simulate(3.0, [(0.5, [case.branch(26, 28)])], rtol=1e-7, atol=1e-9)  # S1
    assert np.all(np.isfinite(run["x"])) and np.max(np.abs(run["omega"] - 1.0)) < 0.01
