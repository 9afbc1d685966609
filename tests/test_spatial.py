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
    common = gym.make("gfm_env/DroopTuningLocal-v1")
    zonal = gym.make("gfm_env/DroopTuningZonal-v1")
    common.reset(seed=5)
    zonal.reset(seed=5)
    for a in (0.3, -0.6, 0.9):
        _, r1, *_, i1 = common.step(np.array([a], dtype=np.float32))
        _, r2, *_, i2 = zonal.step(np.full(5, a, dtype=np.float32))
        assert r1 == r2 and i1["disturbance"] == i2["disturbance"] and i1["area"] == i2["area"]


def test_zonal_action_sets_each_area_s_gfms():
    env = gym.make("gfm_env/DroopTuningZonal-v1")
    env.reset(seed=0)
    a = np.linspace(-1, 1, 5).astype(np.float32)
    *_, info = env.step(a)
    lo, hi = env.unwrapped.config.mp_range
    per_area = lo + 0.5 * (a.astype(float) + 1) * (hi - lo)
    np.testing.assert_allclose(info["mp_per_area"], per_area)
    np.testing.assert_allclose(info["mp_per_gfm"], per_area[gfm_area_index()])


def test_pq_action_sets_mq_and_mq_changes_the_cost():
    env = gym.make("gfm_env/DroopTuningPQ-v1", schedule="fixed", event_area="NETS")
    costs = []
    for a_q in (-1.0, 1.0):
        env.reset(seed=1)
        *_, info = env.step(np.array([0.0, a_q], dtype=np.float32))
        assert info["mq"] == pytest.approx(MQ_RANGE[0] if a_q < 0 else MQ_RANGE[1])
        costs.append(info["J"])
    assert costs[0] != costs[1]


def test_pq_at_the_default_mq_equals_the_common_env():
    local = gym.make("gfm_env/DroopTuningLocal-v1")
    pq = gym.make("gfm_env/DroopTuningPQ-v1")
    lo, hi = MQ_RANGE
    a_q = 2 * (0.05 - lo) / (hi - lo) - 1  # the model's mq
    local.reset(seed=2)
    pq.reset(seed=2)
    for a in (0.1, -0.4):
        r1 = local.step(np.array([a], dtype=np.float32))[1]
        r2 = pq.step(np.array([a, a_q], dtype=np.float32))[1]
        assert r2 == pytest.approx(r1, rel=1e-6)


def test_observed_area_is_the_next_event_s():
    env = gym.make("gfm_env/DroopTuningLocal-v1", observe_area=True)
    layout = ObservationLayout(1, observe_area=True)
    obs, _ = env.reset(seed=4)
    for _ in range(6):
        shown = AREAS[int(layout.unpack(obs).area[0])]
        obs, *_, info = env.step(np.zeros(1, dtype=np.float32))
        assert info["area"] == shown


def test_vector_env_equals_single_envs_in_the_zonal_mode():
    venv = gym.make_vec("gfm_env/DroopTuningZonal-v1", num_envs=3, vectorization_mode="vector_entry_point",
                        observe_area=True)
    venv.reset(seed=10)
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, (3, 5)).astype(np.float32) for _ in range(3)]
    vec = np.array([venv.step(a)[1] for a in actions])
    for i in range(3):
        env = gym.make("gfm_env/DroopTuningZonal-v1", observe_area=True)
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
        gym.make("gfm_env/DroopTuningLocal-v1", **kwargs)


@pytest.mark.parametrize("env_id, n", [("gfm_env/DroopTuningZonal-v1", 5), ("gfm_env/DroopTuningPQ-v1", 2)])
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
