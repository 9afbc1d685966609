"""Loose pins on the calibrated default (docs/calibration.md), so a change that breaks
the paper's shape is caught."""

import numpy as np

from gfm_env.evaluate import score
from gfm_env.linear import modes
from gfm_env.paper import FIG5_DAMPED_MP, REFERENCE_MP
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
