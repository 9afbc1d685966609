"""Detailed machines in the batched engine (``ModelConfig(machines="detailed")``): the same
equations as the reference integrator, at rest from the power flow, an env that steps, and
the classical default untouched."""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gfm_env.detailed import DetailedCase
from gfm_env.grid import get_grid
from gfm_env.parameters import GFMSizing, ModelConfig
from gfm_env.provenance import content_hash
from gfm_env.scenarios import Disturbance, LineTrip, load_pulse
from gfm_env.simulator import System, simulate

ROOT = Path(__file__).resolve().parents[1]
DETAILED = ModelConfig(machines="detailed")


@pytest.fixture(autouse=True)
def _quiet(caplog):
    caplog.set_level(logging.ERROR)  # the grids' unmodelled-record notices


@pytest.mark.parametrize("name", ["ieee68_tf", "kundur"])
def test_the_engine_integrates_the_reference_integrators_equations(name):
    """GFMs inert, H and D unscaled: the engine's SG speeds after a trip (ieee68_tf: GENROU x16,
    DC4B x11, SEXS, IEEEST x12; kundur: GENROU + SEXS + TGOV1, ZSORCE R = 0.0025 pu) are the
    reference integrator's (SciPy on the same machines.py equations) to 1e-8 pu (2.4e-10 and
    1.2e-10 measured over 10 s; Kundur without its stator resistance would be 7e-5 off)."""
    grid = get_grid(name)
    cfg = ModelConfig(sizing=GFMSizing(rating_factor=1e-9), inertia_scale=1.0, damping_scale=1.0, machines="detailed")
    system = System("S1", cfg, grid)
    branch = grid.topologies["S2"][0]
    tr = simulate(system, Disturbance(trips=(LineTrip(branch, t=1.0),)), 0.011, t_end=5.0, dt_out=0.01, rtol=1e-10,
                  atol=1e-12)
    folder = ROOT / "gfm_env" / "grids" / name
    ref = DetailedCase(folder / f"{name}.raw", folder / f"{name}.dyr")
    a, b = (int(v) for v in branch.split("#")[0].split("-"))
    run = ref.simulate(5.0, [(1.0, [ref.branch(a, b, "2" if "#2" in branch else "1")])], dt=0.01, rtol=1e-10,
                       atol=1e-12)
    n = min(len(tr.t), len(run["t"]))
    assert np.max(np.abs(tr.dw_sg[0][:n])) > 1e-4  # the trip moves the machines
    assert np.max(np.abs(tr.dw_sg[0][:n] - (run["omega"][:n] - 1.0))) < 1e-8


@pytest.mark.parametrize("name", ["ieee68_tf", "ieee39", "kundur"])
def test_detailed_machines_start_at_rest_with_the_gfms(name):
    system = System("S1", DETAILED, get_grid(name))
    dx = system.derivatives(system.x0[None], system.network_at(None, 0.0), system.mp_default[None])
    assert system.layout.n_extra > 0 and np.max(np.abs(dx)) < 1e-10


def test_a_load_pulse_is_scored_with_detailed_machines():
    from gfm_env.evaluate import score

    system = System("S1", DETAILED, get_grid("ieee68_tf"))
    sc = score(system, load_pulse(0.1), np.array([0.005, 0.0125, 0.02]))
    assert sc.stable.all() and np.all(np.isfinite(sc.J))
    classical = score(System("S1", ModelConfig(), get_grid("ieee68_tf")), load_pulse(0.1), np.array([0.0125]))
    assert abs(sc.J[1] - classical.J[0]) > 1e-3  # the machines are not the classical ones


def test_the_env_steps_with_detailed_machines_and_check_env_is_clean():
    import warnings

    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    env = gym.make("gfm_env/DroopTuning-v3", grid="ieee68_tf", machines="detailed")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert not caught, [str(w.message) for w in caught]
    env.reset(seed=0)
    _, reward, *_ = env.step(np.array([0.0], dtype=np.float32))
    assert np.isfinite(reward) and env.unwrapped.config.model.machines == "detailed"


def test_the_classical_default_hashes_as_before():
    """``machines`` enters a configuration's hash only when it is not the default, so no
    stamped result goes stale by the field (the hash is the one it had before the field)."""
    assert content_hash(ModelConfig()) == "67d5f907bc1c95d3"
    assert content_hash(DETAILED) != content_hash(ModelConfig())


@pytest.mark.parametrize("kwargs, words", [
    (dict(machines="detailed"), ["machines='detailed'", "grid 'ieee68' has none"]),
    (dict(grid="ieee68_tf", machines="round"), ["machines must be one of", "'classical', 'detailed'"]),
])
def test_bad_machines_are_named(kwargs, words):
    import gymnasium as gym

    with pytest.raises(ValueError) as err:
        gym.make("gfm_env/DroopTuning-v3", **kwargs)
    assert all(w in str(err.value) for w in words), str(err.value)


def test_the_reproduce_flag_refuses_a_grid_without_dyr(tmp_path):
    res = subprocess.run([sys.executable, "-m", "gfm_env.experiments.cli", "reproduce", "--machines", "detailed",
                          "--out", str(tmp_path / "out")], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "--machines detailed" in res.stderr and "Traceback" not in res.stderr
