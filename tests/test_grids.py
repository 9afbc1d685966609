"""The envs and the study on every shipped grid: every id and kind sized from the grid, clean
checkers, the stated rules (GFM sites, topologies, areas, events), the default grid untouched."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import gfm_env
from gfm_env.config import make_config
from gfm_env.grid import GRIDS, as_grid, from_psse, get_grid, is_default
from gfm_env.provenance import content_hash

KINDS = ("DroopTuning", "DroopTuningSwitching", "DroopTuningRandom", "DroopTuningMIMO", "DroopTuningLocal",
         "DroopTuningZonal", "DroopTuningPQ")
OTHER = sorted(set(GRIDS) - {"ieee68"})


@pytest.mark.parametrize("name", OTHER)
def test_the_paper_env_steps_on_every_grid_with_a_finite_reward(name):
    env = gym.make("gfm_env/DroopTuning-v3", grid=name)
    env.reset(seed=0)
    _, reward, *_ = env.step(env.action_space.sample())
    assert np.isfinite(reward) and reward < 0


@pytest.mark.parametrize("name", OTHER)
@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_is_sized_from_the_grid_and_passes_both_checkers(name, kind):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    grid = get_grid(name)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker's warning fails the test
        env = gym.make(f"gfm_env/{kind}-v3", grid=name, n_events=3)
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
    cfg = env.unwrapped.config
    gains = {"per_gfm": grid.n_gfm, "zonal": len(grid.areas)}.get(cfg.action, 1)
    assert env.action_space.shape == (gains + cfg.tune_mq,)
    obs, _ = env.reset(seed=1)
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(reward) and info["topology"] in grid.topologies
        if cfg.event_area is not None:
            assert info["area"] in grid.areas
    assert truncated
    if cfg.observe_topology or cfg.observe_area:  # one-hots as long as the grid's lists
        assert obs.shape == env.observation_space.shape


def test_a_grid_object_works_as_its_name_does():
    grid = get_grid("kundur")
    a, b = gym.make("gfm_env/DroopTuning-v3", grid="kundur"), gym.make("gfm_env/DroopTuning-v3", grid=grid)
    a.reset(seed=3), b.reset(seed=3)
    action = np.array([0.2], dtype=np.float32)
    assert a.step(action)[1] == b.step(action)[1]
    assert content_hash(a.unwrapped.config) == content_hash(b.unwrapped.config)
    with pytest.raises(ValueError, match=r"grid must be one of \['ieee39', 'ieee68', 'ieee68_tf', 'kundur'\]"):
        make_config(grid="nosuch")
    with pytest.raises(TypeError, match="grid must be a str or Grid"):
        make_config(grid=39)


def test_the_default_grid_leaves_every_hash_and_the_68_bus_names_as_they_were():
    assert is_default("ieee68") and is_default(get_grid()) and not is_default("ieee68_tf")
    g = get_grid()
    assert g.n_gfm == 35 and g.topology_names == ("S1", "S2", "S3", "S4")
    assert g.areas == ("NETS", "NYPS", "AREA3", "AREA4", "AREA5")
    assert content_hash(make_config()) == content_hash(make_config(grid=g)) == content_hash(make_config(grid="ieee68"))
    assert content_hash(make_config(grid="ieee39")) != content_hash(make_config())


def test_the_stated_rules_on_the_shipped_grids():
    for name in GRIDS:
        grid = get_grid(name)
        c = grid.case
        assert grid.gfm_buses == c.load_buses  # every bus with load hosts a GFM
        assert grid.topologies["S1"] == ()
        for out in grid.topologies.values():  # N-1 (N-2 for S3), connected, converging
            from gfm_env.grid import base_power_flow
            from gfm_env.network import is_connected

            rows = [c.branch_index(b) for b in out]
            assert is_connected(c, rows) and np.all(np.isfinite(base_power_flow(c, "", rows)))
        assert set(grid.bus_area) == {int(b) for b in c.bus}
        assert all(any(grid.bus_area[b] == a for b in grid.gfm_buses) for a in grid.areas)  # each area holds GFMs
        for case, schedule in grid.cases.items():
            assert schedule == gfm_env.grid.PAPER_CASES[case]
    assert get_grid("ieee68_tf").topologies == get_grid("ieee68").topologies  # the paper's S1-S4 on both 68-bus
    assert get_grid("kundur").topology_names == ("S1", "S2", "S4")  # the N-2 of its two ties does not converge
    assert sorted(get_grid("kundur").cases) == [1, 2]


def test_a_users_own_files_make_a_grid_by_the_same_rules(tmp_path):
    """``Grid.from_psse`` on the RAW v30 Kundur of RLGC with explicit GFM sites and topologies."""
    from pathlib import Path

    from gfm_env.grid import Grid

    data = Path(__file__).resolve().parent / "data" / "psse"
    grid = Grid.from_psse(data / "kundur_rlgc_v30.raw", data / "kundur_rlgc_gencls.dyr", gfm_sites=[9, 7],
                          topologies={"S1": (), "S2": ("7-8",)}, name="mine")
    assert grid.gfm_buses == (9, 7) and grid.topology_names == ("S1", "S2") and sorted(grid.cases) == [1]
    with pytest.raises(ValueError, match=r"gfm_sites: bus 8 of grid 'mine' has no load"):
        Grid.from_psse(data / "kundur_rlgc_v30.raw", data / "kundur_rlgc_gencls.dyr", gfm_sites=[7, 8], name="mine")
    env = gym.make("gfm_env/DroopTuningSwitching-v3", grid=grid, case=1, n_events=31)
    env.reset(seed=0)
    seen = {env.step(env.action_space.sample())[4]["topology"] for _ in range(31)}
    assert seen == {"S1", "S2"}
    with pytest.raises(ValueError, match=r"case must be one of \[1\] \(grid mine\), got 3"):
        make_config(grid=grid, schedule="case", case=3)
    with pytest.raises(ValueError, match="topology must be one of"):
        make_config(grid=grid, topology="S4")
    auto = from_psse(data / "ieee39_rlgc_v30.raw", data / "ieee39_rlgc.dyr", name="ieee39_rlgc")
    assert auto.topology_names == ("S1", "S2", "S3", "S4") and auto.n_gfm == len(auto.case.load_buses)


def test_the_sweep_on_another_grid_finds_an_optimum_per_topology(tmp_path):
    import subprocess
    import sys

    from gfm_env.results import read_frame

    out = tmp_path / "sweep"
    subprocess.run([sys.executable, "-m", "gfm_env.experiments.cli", "sweep", "--grid", "ieee39", "--quick", "--out",
                    str(out)], check=True, capture_output=True, timeout=600)
    rows = read_frame(out / "sweep.csv")
    assert set(rows["scenario"]) == set(get_grid("ieee39").topology_names)
    for _, on in rows[rows["mp"] <= 0.022].groupby("scenario"):
        assert on["J"].idxmin() is not None and on["stable"].all()
    assert (out / "sweep.png").is_file()


def test_as_grid_names_the_grids():
    assert as_grid(None) is get_grid() and as_grid("kundur") is get_grid("kundur")
    with pytest.raises(TypeError, match="grid must be a grid name"):
        as_grid(3.9)
