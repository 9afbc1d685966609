"""The compiled core's interface: the state layout, the packed parameters and the model bundle.

The solver integrates one :class:`gfm_env.model.Model` through the hooks of
:mod:`gfm_env.model`; the layout and the parameter vectors follow name tuples.
"""

import ast
import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from gfm_env import devices
from gfm_env.devices import (
    GFM_ROWS,
    GFM_STATES,
    SCALAR_FIELDS,
    SCALARS,
    SG_ROWS,
    SG_STATES,
    REGFMA1Params,
    StateLayout,
    gfm_index,
)
from gfm_env.model import ANGLE_LIMIT, N_RECORD_NET, OMEGA_LIMIT, Model, Record
from gfm_env.scenarios import default_disturbance
from gfm_env.simulator import get_system, simulate
from gfm_env.solver import integrate_row

SOLVER = Path(__file__).resolve().parents[1] / "gfm_env" / "solver.py"


def test_the_solver_names_no_device():
    """solver.py imports the model only through gfm_env.model and names no device quantity:
    no SG or GFM name, no unit count, no packed device array."""
    tree = ast.parse(SOLVER.read_text())
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert {m for m in imported if m and m.startswith("gfm_env")} == {"gfm_env.integrate", "gfm_env.model"}
    names = {node.id for node in ast.walk(tree) if isinstance(node, ast.Name)}
    names |= {node.attr for node in ast.walk(tree) if isinstance(node, ast.Attribute)}
    names |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) for alias in node.names}
    names |= {arg.arg for node in ast.walk(tree) if isinstance(node, ast.FunctionDef) for arg in node.args.args}
    device = {name for name in names if re.search(r"(?i)(^|_)(sg|gfm)", name)
              or name in {"ns", "ng", "sgp", "gp", "sc", "mp", "modes", "limited", "Ys", "Yr", "Yi", "Yc"}}
    assert device == set(), f"solver.py names device quantities: {sorted(device)}"


def test_the_state_layout_matches_the_compiled_index():
    layout = StateLayout(n_sg=3, n_gfm=4)
    seen = np.zeros(layout.n_states, dtype=int)
    for name in SG_STATES:
        seen[layout.block("sg", name)] += 1
    for k, name in enumerate(GFM_STATES):
        block = layout.block("gfm", name)
        assert [gfm_index(k, j, 3, 4) for j in range(4)] == list(range(block.start, block.stop))
        seen[block] += 1
    assert np.all(seen == 1)  # the blocks tile the state
    assert len(layout.names()) == layout.n_states and layout.names()[layout.block("gfm", "Pf").start] == "gfm.Pf[0]"


def test_the_system_splits_its_state_by_the_layout():
    system = get_system("S1")
    x = np.arange(2 * system.n_states, dtype=float).reshape(2, -1)
    sg, gfm = system.split(x)
    assert sg.shape == (2, len(SG_STATES), system.n_sg) and gfm.shape == (2, len(GFM_STATES), system.n_gfm)
    for k, name in enumerate(GFM_STATES):
        assert np.array_equal(gfm[:, k], x[:, system.layout.block("gfm", name)])
    assert np.array_equal(sg[:, 1], x[:, system.layout.block("sg", "domega")])


@pytest.mark.parametrize("device, name", [("pv", "delta"), ("gfm", "omega"), ("sg", "Pf")])
def test_an_unknown_block_names_the_known_ones(device, name):
    with pytest.raises(ValueError, match="must be one of"):
        StateLayout(16, 35).block(device, name)


def test_the_packed_parameters_follow_their_name_tuples():
    """Each packed entry is the attribute its name says; each index constant points at its name."""
    fields = {f.name for f in dataclasses.fields(REGFMA1Params)}
    assert set(SCALAR_FIELDS) <= fields and SCALARS[:len(SCALAR_FIELDS)] == SCALAR_FIELDS
    system = get_system("S1")
    sgp, gp, sc = system.params
    p = system.gfm.p
    for k, name in enumerate(SCALAR_FIELDS):
        assert sc[k] == float(getattr(p, name))
    assert tuple(sc[len(SCALAR_FIELDS):]) == devices.pade_delay(p.p_measurement_delay, p.p_pade_order)
    for k, name in enumerate(SG_ROWS):
        assert np.array_equal(sgp[k], getattr(system.sg, name))
    for k, name in enumerate(GFM_ROWS):
        assert np.array_equal(gp[k], getattr(system.gfm, name))
    for const, name in [("MQ", "mq"), ("TPF", "TPf"), ("EMIN", "Emin"), ("KIQMAX", "kiqmax"),
                        ("ILIM", "current_limiter"), ("PMD", "pmd"), ("PMT", "pmt")]:
        assert getattr(devices, const) == SCALARS.index(name)
    for const, name in [("G_S", "S"), ("G_ZX", "Zx"), ("G_IMAX", "Imax_sys")]:
        assert getattr(devices, const) == GFM_ROWS.index(name)
    for k, name in enumerate(GFM_STATES):
        assert getattr(devices, name.upper()) == k


def test_one_row_integrates_from_one_model_argument():
    """integrate_row takes the row's model as one bundle; called directly it gives the
    simulator's numbers bit for bit."""
    system = get_system("S1")
    event = default_disturbance()
    tr = simulate(system, event, 0.011, t_end=2.0)
    sgp, gp, sc = system.params
    Y = system.network_at(event, 0.5)
    t_out = tr.t
    rec = Record(np.empty((len(t_out), system.n_sg)), np.empty((len(t_out), system.n_gfm)),
                 np.empty((N_RECORD_NET, 1, system.n_gfm)))
    breaks = [b for b in event.breakpoints() if b < 2.0] + [2.0]
    mats = [system.network_at(event, 0.5 * (a + b)) for a, b in zip([0.0, *breaks[:-1]], breaks)]
    model = Model(np.full(system.n_gfm, 0.011), sgp, gp, sc, np.ascontiguousarray(np.stack(mats)), OMEGA_LIMIT,
                  ANGLE_LIMIT)
    counters = np.zeros(3, dtype=np.int64)
    t_fail = integrate_row(system.x0.copy(), np.arange(len(breaks)), np.array(breaks, dtype=float), len(breaks),
                           t_out, 1e-5, 1e-8, -1.0, False, model, rec, counters)
    assert Y.shape == mats[0].shape and np.isinf(t_fail)
    assert np.array_equal(rec.gfm, tr.dw_gfm[0]) and np.array_equal(rec.sg, tr.dw_sg[0])
    assert counters[0] == tr.stats.n_steps
