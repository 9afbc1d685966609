"""Spatial droop: the five areas, localised events, zonal and P+Q actions, the area observation,
and the multivariable ESC tuners."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gfm_env  # noqa: F401 - registers the ids
from agents.mimo import CoordinateRelayESC, MultiPerturbationESC, dither_frequencies
from gfm_env.areas import AREAS, branches_within, bus_areas, gfm_area_index, load_buses_of, tie_lines
from gfm_env.case68 import load_case68
from gfm_env.config import MQ_RANGE
from gfm_env.observation import ObservationLayout
from gfm_env.scenarios import DisturbanceSampler


def test_areas_reproduce_the_standard_partition():
    """Generator areas from the data; buses by nearest generator; the NETS-NYPS ties are the
    Task-Force report's 60-61, 53-54 and 27-53."""
    assert [len(load_buses_of(a)) for a in AREAS] == [17, 12, 2, 1, 3]
    assert sorted(b for a in AREAS for b in load_buses_of(a)) == list(load_case68().load_buses)
    areas = bus_areas()
    assert [areas[g] for g in range(1, 17)] == ["NETS"] * 9 + ["NYPS"] * 4 + ["AREA3", "AREA4", "AREA5"]
    nets_nyps = {frozenset(map(int, t.split("-"))) for t in tie_lines()
                 if {areas[int(b)] for b in t.split("-")} == {"NETS", "NYPS"}}
    assert nets_nyps == {frozenset({60, 61}), frozenset({53, 54}), frozenset({27, 53})}
    assert np.bincount(gfm_area_index()).tolist() == [17, 12, 2, 1, 3]


@pytest.mark.parametrize("area", AREAS)
def test_localised_events_stay_in_their_area(area):
    sampler, rng = DisturbanceSampler(trip_probability=1.0), np.random.default_rng(3)
    own = set(branches_within(area))
    for _ in range(20):
        ev = sampler.sample(rng, "S1", area)
        assert set(ev.loads[0].buses) <= set(load_buses_of(area))
        assert all(t.branch in own for t in ev.trips)


def test_unconfined_sampler_draws_as_before():
    """area=None consumes the generator exactly as the sampler always did."""
    a, b = np.random.default_rng(7), np.random.default_rng(7)
    s = DisturbanceSampler()
    assert [s.sample(a, "S2") for _ in range(30)] == [s.sample(b, "S2", None) for _ in range(30)]


def test_zonal_gains_equal_to_a_common_gain_give_the_common_env_bit_for_bit():
    common = gym.make("gfm_env/DroopTuningLocal-v2")
    zonal = gym.make("gfm_env/DroopTuningZonal-v2")
    common.reset(seed=5)
    zonal.reset(seed=5)
    for a in (0.3, -0.6, 0.9):
        _, r1, *_, i1 = common.step(np.array([a], dtype=np.float32))
        _, r2, *_, i2 = zonal.step(np.full(5, a, dtype=np.float32))
        assert r1 == r2 and i1["disturbance"] == i2["disturbance"] and i1["area"] == i2["area"]


def test_zonal_action_sets_each_area_s_gfms():
    env = gym.make("gfm_env/DroopTuningZonal-v2")
    env.reset(seed=0)
    a = np.linspace(-1, 1, 5).astype(np.float32)
    *_, info = env.step(a)
    lo, hi = env.unwrapped.config.mp_range
    per_area = lo + 0.5 * (a.astype(float) + 1) * (hi - lo)
    np.testing.assert_allclose(info["mp_per_area"], per_area)
    np.testing.assert_allclose(info["mp_per_gfm"], per_area[gfm_area_index()])


def test_pq_action_sets_mq_and_mq_changes_the_cost():
    env = gym.make("gfm_env/DroopTuningPQ-v2", schedule="fixed", event_area="NETS")
    costs = []
    for a_q in (-1.0, 1.0):
        env.reset(seed=1)
        *_, info = env.step(np.array([0.0, a_q], dtype=np.float32))
        assert info["mq"] == pytest.approx(MQ_RANGE[0] if a_q < 0 else MQ_RANGE[1])
        costs.append(info["J"])
    assert costs[0] != costs[1]


def test_pq_at_the_default_mq_equals_the_common_env():
    local = gym.make("gfm_env/DroopTuningLocal-v2")
    pq = gym.make("gfm_env/DroopTuningPQ-v2")
    lo, hi = MQ_RANGE
    a_q = 2 * (0.05 - lo) / (hi - lo) - 1  # the model's mq
    local.reset(seed=2)
    pq.reset(seed=2)
    for a in (0.1, -0.4):
        r1 = local.step(np.array([a], dtype=np.float32))[1]
        r2 = pq.step(np.array([a, a_q], dtype=np.float32))[1]
        assert r2 == pytest.approx(r1, rel=1e-6)


def test_observed_area_is_the_next_event_s():
    env = gym.make("gfm_env/DroopTuningLocal-v3", observe_area=True)
    layout = ObservationLayout(1, observe_area=True)
    obs, _ = env.reset(seed=4)
    for _ in range(6):
        shown = AREAS[int(layout.unpack(obs).area[0])]
        obs, *_, info = env.step(np.zeros(1, dtype=np.float32))
        assert info["area"] == shown


def test_vector_env_equals_single_envs_in_the_zonal_mode():
    venv = gym.make_vec("gfm_env/DroopTuningZonal-v2", num_envs=3, vectorization_mode="vector_entry_point",
                        observe_area=True)
    venv.reset(seed=10)
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, (3, 5)).astype(np.float32) for _ in range(3)]
    vec = np.array([venv.step(a)[1] for a in actions])
    for i in range(3):
        env = gym.make("gfm_env/DroopTuningZonal-v2", observe_area=True)
        env.reset(seed=10 + i)
        assert [env.step(a[i])[1] for a in actions] == vec[:, i].tolist()


@pytest.mark.parametrize("kwargs, match", [
    ({"zonal": True, "per_gfm": True}, "per_gfm and zonal are exclusive"),
    ({"mq_range": (0.1, 0.05)}, "mq_range must be positive and increasing"),
    ({"mq_range": (0.0, 0.05)}, "mq_range must be positive and increasing"),
    ({"event_area": "NEPOOL"}, r"event_area must be None, 'random' or one of \['NETS'"),
    ({"event_area": "NETS", "disturbance": "paper"}, "event_area needs disturbance='random'"),
    ({"observe_area": True, "event_area": None}, "observe_area needs event_area"),
])
def test_bad_spatial_arguments_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("gfm_env/DroopTuningLocal-v2", **kwargs)


@pytest.mark.parametrize("env_id, n", [("gfm_env/DroopTuningZonal-v2", 5), ("gfm_env/DroopTuningPQ-v2", 2)])
def test_action_of_the_wrong_dimension_is_named(env_id, n):
    env = gym.make(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=rf"action must have shape \({n},\)"):
        env.step(np.zeros(n + 1, dtype=np.float32))


# -- the multivariable tuners -------------------------------------------------------------
def test_dither_frequencies_are_distinct_and_avoid_each_other_s_combinations():
    w = dither_frequencies(5)
    assert len(set(w.tolist())) == 5 and np.all((w > 0) & (w < np.pi))
    i, j = np.triu_indices(5, 1)
    combos = np.concatenate([w[i] + w[j], np.abs(w[i] - w[j])])
    combos = np.where(combos > np.pi, 2 * np.pi - combos, combos)
    assert np.min(np.abs(combos[:, None] - w[None, :])) > 1e-3
    assert len(set(dither_frequencies(36).tolist())) == 36


@pytest.mark.parametrize("agent_cls", [MultiPerturbationESC, CoordinateRelayESC])
def test_multivariable_esc_lowers_the_cost_of_a_separable_quadratic(agent_cls):
    """On J = Σ_i (x_i - x*_i)^2 (no simulation), both tuners move every channel towards
    its own optimum: the protocol (observation in, one action row per env) for any dimension."""
    n = 3
    target = np.array([-0.4, 0.1, 0.5])
    agent = agent_cls(n_actions=n)
    layout = ObservationLayout(n)
    x = np.full(n, 0.8)
    J = 0.0
    first = None
    for t in range(400):
        obs = layout.pack(x, J, np.zeros(4), t / 400, "S1")[None]
        x = agent.predict(obs, episode_start=np.array([t == 0]))[0][0].astype(float)
        J = float(np.sum((x - target) ** 2)) * 10
        first = J if first is None else first
    assert J < 0.25 * first


def test_multivariable_esc_rejects_bad_parameters():
    with pytest.raises(ValueError, match="frequencies must be 2 distinct"):
        MultiPerturbationESC(n_actions=2, frequencies=np.array([0.5, 0.5]))
    with pytest.raises(ValueError, match="dwell must be an integer >= 1"):
        CoordinateRelayESC(n_actions=2, dwell=0)
    with pytest.raises(ValueError, match="x0 must lie in"):
        CoordinateRelayESC(n_actions=2, x0=[0.0, 2.0])


# -- the multi-dimensional oracle ----------------------------------------------------------
@pytest.fixture(scope="module")
def local_events():
    from gfm_env.config import make_config
    from gfm_env.env import event_plan
    from gfm_env.experiments.oracle import CostTable

    kwargs = {**gfm_env.ENV_IDS["gfm_env/DroopTuningLocal-v2"], "n_events": 4}
    cfg = make_config(**kwargs)
    plan = event_plan(cfg, 3000)
    best = CostTable(cfg).optimum(plan)
    lo, hi = cfg.mp_range
    return kwargs, plan, best, np.array([2 * (o.mp - lo) / (hi - lo) - 1 for o in best])


def test_zonal_oracle_starts_at_the_common_optimum_and_never_rises(local_events, tmp_path):
    from gfm_env.config import make_config
    from gfm_env.experiments.mimo_oracle import VectorCostTable

    kwargs, plan, best, a0 = local_events
    cfg = make_config(**{**kwargs, "action": "zonal"})
    table = VectorCostTable(cfg, tmp_path, grid=5, golden_rounds=2, passes=1)
    start = np.repeat(a0[:, None], 5, axis=1)
    # The common optimum, bit for bit where the gain survives the action round trip
    # mp -> a0 -> mp exactly; where that is 1 ulp off, J follows to ~1e-16.
    from gfm_env.env import gains_of

    exact = gains_of(cfg, start)[0][:, 0] == np.array([o.mp for o in best])
    J0, J_best = table.cost(plan, start), np.array([o.J for o in best])
    assert exact.any() and np.array_equal(J0[exact], J_best[exact])
    assert np.allclose(J0, J_best, rtol=1e-12, atol=0)
    found = table.optimum(plan, start)
    assert all(f.J <= j0 for f, j0 in zip(found, J0))
    # Every evaluation it made is at least its optimum (it keeps the best it saw).
    for ev, f in zip(plan, found):
        from gfm_env.experiments.oracle import event_hash

        seen = [j for k, j in table.evals.items() if k.startswith(event_hash(ev) + "|")]
        assert min(seen) == f.J
    again = VectorCostTable(cfg, tmp_path, grid=5, golden_rounds=2, passes=1)
    assert again.optimum(plan, start) == found and again.n_simulated == 0  # from the cache


def test_mimo_oracle_cache_that_does_not_parse_is_set_aside(local_events, tmp_path):
    from gfm_env.config import make_config
    from gfm_env.experiments.mimo_oracle import VectorCostTable

    kwargs, plan, _, a0 = local_events
    cfg = make_config(**{**kwargs, "tune_mq": True})
    table = VectorCostTable(cfg, tmp_path, grid=3, golden_rounds=0, passes=1)
    table.cost(plan[:1], np.array([[a0[0], 0.0]]))
    table.save()
    table.path.write_text("{ not json")
    fresh = VectorCostTable(cfg, tmp_path, grid=3, golden_rounds=0, passes=1)
    assert fresh.evals == {} and table.path.with_name(table.path.name + ".corrupt").exists()


def test_mimo_oracle_rejects_bad_arguments(local_events):
    from gfm_env.config import make_config
    from gfm_env.experiments.mimo_oracle import VectorCostTable
    from gfm_env.experiments.oracle import CostTable

    kwargs, plan, _, _ = local_events
    cfg = make_config(**{**kwargs, "action": "zonal"})
    with pytest.raises(ValueError, match="grid must be an integer >= 3"):
        VectorCostTable(cfg, grid=2)
    with pytest.raises(ValueError, match=r"actions must lie in \[-1, 1\]"):
        VectorCostTable(cfg).cost(plan[:1], np.full((1, 5), 1.5))
    with pytest.raises(ValueError, match="the scalar oracle needs a common gain"):
        CostTable(cfg)


# -- the study -----------------------------------------------------------------------------
def test_spatial_cli_names_bad_flags(tmp_path):
    import subprocess
    import sys

    for args, flag in ((["--lists", "0"], "--lists must be a positive integer, got 0"),
                       (["--executor", "mpi"], "--executor must be one of local, ray")):
        res = subprocess.run([sys.executable, "-m", "gfm_env.experiments.cli", "spatial", "--quick", "--out",
                              str(tmp_path), *args], capture_output=True, text=True, timeout=300)
        assert res.returncode == 2 and flag in res.stderr and "Traceback" not in res.stderr


def test_spatial_budget_rejects_more_per_gfm_lists_than_lists():
    from gfm_env.experiments.spatial import SpatialBudget

    with pytest.raises(ValueError, match="per_gfm_lists must be at most lists=1"):
        SpatialBudget(lists=1, n_events=6, per_gfm_lists=2, train_events=8, train_seeds=1, checkpoint_every=8)
    with pytest.raises(ValueError, match=r"modes must be among"):
        SpatialBudget(lists=1, n_events=6, per_gfm_lists=1, train_events=8, train_seeds=1, checkpoint_every=8,
                      modes=("hexagonal",))


@pytest.mark.slow
def test_quick_spatial_study(tmp_path):
    """``gfm-env spatial --quick``: every file stamped; the oracles never above the common
    optimum; the captured share recomputed from the traces; a rerun redoes nothing."""
    from gfm_env.experiments.spatial import QUICK, SpatialStudy, episode_table, write_readme
    from gfm_env.provenance import status
    from gfm_env.results import read_csv

    study = SpatialStudy(tmp_path, QUICK)
    study.run()
    for name in ("spatial_oracle.csv", "spatial_traces.csv", "spatial_summary.csv", "spatial_learning_curve.csv"):
        assert status(tmp_path / name) == "ok", name
    assert (tmp_path / "spatial_network.png").stat().st_size > 0
    oracle = read_csv(tmp_path / "spatial_oracle.csv")
    assert {r["mode"] for r in oracle} == {"common", "zonal", "pq", "per_gfm"}
    # Never above the common optimum, up to the action lattice: the env maps an action a to
    # lo + 0.5 (a + 1) (hi - lo), which cannot hit every gain, so a start 1 ulp off costs ~1e-16 more.
    assert all(float(r["J_star"]) <= float(r["J_common"]) * (1 + 1e-12) for r in oracle)
    rows, totals = episode_table(tmp_path)
    traces = read_csv(tmp_path / "spatial_traces.csv")
    row = rows[(rows["mode"] == "zonal") & (rows["agent"] == "ppo") & (rows["train_events"] == -1)].iloc[0]
    J = sum(float(t["J"]) for t in traces if t["mode"] == "zonal" and t["agent"] == "ppo"
            and int(t["train_seed"]) == row["train_seed"] and t["train_events"] == "-1")
    t = totals["zonal"][row["list_seed"]]
    assert row["captured"] == pytest.approx((t["common"] - J) / (t["common"] - t["star"]))
    stamps = {p.name: p.read_text() for p in tmp_path.glob("*.stamp.json")}
    oracle_mtime = (tmp_path / "spatial_oracle.csv").stat().st_mtime_ns
    SpatialStudy(tmp_path, QUICK).run()
    assert (tmp_path / "spatial_oracle.csv").stat().st_mtime_ns == oracle_mtime
    assert {p.name: p.read_text() for p in tmp_path.glob("spatial_oracle.csv.stamp.json")} == \
        {k: v for k, v in stamps.items() if k == "spatial_oracle.csv.stamp.json"}
    readme = tmp_path / "README.md"
    from gfm_env.experiments.spatial import README_BEGIN, README_END

    readme.write_text(f"x\n{README_BEGIN}\n{README_END}\ny\n")
    write_readme(tmp_path, readme)
    assert "**zonal (5 gains)**" in readme.read_text() and "| SAC |" in readme.read_text()
