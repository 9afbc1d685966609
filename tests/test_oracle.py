"""The per-event oracle and the v1 penalty: J* is a true lower bound, instability never pays."""

import logging

import gymnasium as gym
import numpy as np
import pytest

from gfm_env.config import make_config
from gfm_env.env import DroopTuningVectorEnv, event_plan
from gfm_env.evaluate import TERM_CAP, charged_cost, reference_terms, score, unstable_cost
from gfm_env.experiments.oracle import CostTable, event_hash
from gfm_env.metrics import CostSpec
from gfm_env.paper import WEIGHTS
from gfm_env.scenarios import Disturbance, LineTrip, LoadChange, default_disturbance
from gfm_env.simulator import get_system

RANDOM_V1 = {"schedule": "random", "disturbance": "random", "penalty": "capped", "observe_progress": True}


@pytest.fixture(scope="module")
def plan():
    return event_plan(make_config(**RANDOM_V1, n_events=6), seed=1000)


def test_event_plan_is_what_the_env_steps_through(plan):
    """The oracle's events are exactly the env's: same topology, same J at the same gain."""
    venv = DroopTuningVectorEnv(num_envs=1, **RANDOM_V1, n_events=6)
    venv.reset(seed=1000)
    table = CostTable(make_config(**RANDOM_V1), None)
    for t, event in enumerate(plan):
        _, reward, _, _, info = venv.step(np.array([[0.3 - 0.1 * t]]))
        assert info["topology"][0] == event.topology
        assert info["disturbance"][0] == event.disturbance.name
        assert table.cost([(event, info["mp"][0])])[0] == -reward[0]  # bit for bit


def test_oracle_is_below_every_gain_tried_and_cached(plan, tmp_path, caplog):
    cfg = make_config(**RANDOM_V1)
    table = CostTable(cfg, tmp_path)
    optima = table.optimum(plan)
    for event, opt in zip(plan, optima):
        seen = table.evals[event_hash(event)]
        assert len(seen) >= 21 + 14
        assert opt.J == min(J for mp, J in seen.items() if cfg.mp_range[0] <= mp <= cfg.mp_range[1])
        assert cfg.mp_range[0] <= opt.mp <= cfg.mp_range[1]
    # A fine scan never finds a lower J than the oracle by more than the flat bottom's curvature allows.
    fine = np.linspace(*cfg.mp_range, 77)
    J = table.cost([(plan[0], mp) for mp in fine])
    assert optima[0].J <= J.min() + 1e-3 * abs(J.min())
    again = CostTable(cfg, tmp_path)  # from disk: no simulation
    assert again.optimum(plan) == optima and again.n_simulated == 0
    again.path.write_text('{"scoring_hash": ')  # truncated cache: rebuilt, with a warning naming it
    with caplog.at_level(logging.WARNING):
        rebuilt = CostTable(cfg, tmp_path)
    assert "unreadable" in caplog.text and rebuilt.path.name in caplog.text
    assert rebuilt.optima == {}


def test_an_edited_cache_entry_is_caught_set_aside_and_recomputed(plan, tmp_path, caplog):
    """Every entry of the cache is sealed: an edited J* is named, set aside and computed
    again, so it never reaches a result; the untouched entries are reused."""
    import json

    cfg = make_config(**RANDOM_V1)
    table = CostTable(cfg, tmp_path)
    optima = table.optimum(plan[:2])
    data = json.loads(table.path.read_text())
    name = next(iter(data["sections"]["optima"]))
    true = table.optima[name]
    data["sections"]["optima"][name]["v"][1] *= 1.1  # J* edited by 10 %
    table.path.write_text(json.dumps(data))
    with caplog.at_level(logging.WARNING):
        again = CostTable(cfg, tmp_path)
    assert "do not match their seal" in caplog.text and f"optima/{name}" in caplog.text
    assert name not in again.optima and len(again.optima) == len(optima) - 1
    assert again.optimum(plan[:2]) == optima  # recomputed from the (intact) evaluations: the true J*
    assert again.n_simulated == 0
    rejected = json.loads(table.path.with_name(table.path.name + ".rejected.json").read_text())
    assert f"optima/{name}" in rejected
    assert CostTable(cfg, tmp_path).optima[name] == true  # and saved again with its seal


def test_sealed_entries_of_another_layout_are_named_and_rebuilt(tmp_path, caplog):
    """An entry sealed correctly but not in the layout this version writes (another version's
    cache under the same key) is dropped with a warning naming the file, for both oracles."""
    from gfm_env.experiments.mimo_oracle import VectorCostTable
    from gfm_env.experiments.oracle import SealedCache

    for table in (CostTable(make_config(**RANDOM_V1), tmp_path),
                  VectorCostTable(make_config(**RANDOM_V1, action="zonal"), tmp_path)):
        SealedCache(table.path, table.key).save({"optima": {"e": "not a pair"}})
        caplog.clear()
        with caplog.at_level(logging.WARNING):
            again = type(table)(table.cfg, tmp_path)
        assert f"{table.path} has entries of another layout" in caplog.text
        assert again.optima == {} and again.evals == {}


def test_static_oracle_is_the_best_fixed_gain(plan):
    table = CostTable(make_config(**RANDOM_V1), None)
    best = table.best_fixed_gains([plan])[0]
    totals = [table.cost([(e, mp) for e in plan]).sum() for mp in table.grid()]
    assert best.J <= min(totals)
    assert best.J == pytest.approx(table.cost([(e, best.mp) for e in plan]).sum())


def test_capped_penalty_always_worse_than_stable():
    """A huge stable event is capped below the unstable cost; an unstable one pays it."""
    system = get_system("S1")
    big = Disturbance(loads=(LoadChange(0.8, t_off=5.0),), trips=(LineTrip("40-41", t=1.0),), name="big")
    ref = reference_terms("S1", system.config, default_disturbance(), CostSpec())  # the scenario's references
    sc = score(system, [big, big], np.array([0.004, 0.2]), refs=[ref, ref])  # 0.2 pu: far above the critical gain
    assert sc.stable[0] and not sc.stable[1]
    assert sc.J[0] > unstable_cost(WEIGHTS)  # uncapped, this stable event would cost more than instability
    assert max(v[0] for v in sc.normalised.values()) > TERM_CAP  # and the cap binds
    capped = charged_cost(sc, WEIGHTS, "capped")
    assert capped[0] <= TERM_CAP * sum(WEIGHTS.values()) < capped[1] == unstable_cost(WEIGHTS)
    assert charged_cost(sc, WEIGHTS, "constant", 100.0)[1] == 100.0
    with pytest.raises(ValueError, match="penalty must be"):
        charged_cost(sc, WEIGHTS, "soft")


def test_penalty_on_the_benchmark_lists():
    """On the quick benchmark's random lists, at every gain the oracle tried, each unstable
    event costs more than every stable event of its list and topology."""
    from gfm_env.experiments.benchmark import QUICK, evaluation_lists

    cfg = make_config(**RANDOM_V1)
    table = CostTable(cfg, None)
    for events in evaluation_lists(QUICK)["random"].values():
        table.optimum(events)
        for topology in {e.topology for e in events}:
            J = [j for e in events if e.topology == topology for j in table.evals[event_hash(e)].values()]
            stable = [j for j in J if j != unstable_cost(cfg.cost.weights)]
            assert max(stable) < unstable_cost(cfg.cost.weights)


def test_v1_ids_registered_next_to_v0():
    for task in ("DroopTuning", "DroopTuningSwitching", "DroopTuningRandom", "DroopTuningMIMO"):
        for version, penalty in ((0, "constant"), (1, "capped"), (2, "capped"), (3, "capped")):
            assert make_config(**gym.spec(f"gfm_env/{task}-v{version}").kwargs).penalty == penalty


@pytest.mark.parametrize("reuse", [True, False])
def test_one_golden_section_search_serves_both_oracles(reuse):
    """golden_section brackets each problem's minimum, batched: with reuse one new point per
    round (the scalar oracle), else both interior points afresh (the vector oracle)."""
    from gfm_env.experiments.oracle import golden_section

    centre = np.array([0.2, -0.55, 0.9])
    calls = []

    def f(points):
        calls.append(points.shape[0])
        return (points - centre) ** 2

    a, b = golden_section(np.full(3, -1.0), np.full(3, 1.0), f, rounds=30, reuse=reuse)
    assert np.all(a <= centre) and np.all(centre <= b) and np.all(b - a < 2.0 * 0.6181 ** 30)
    assert sum(calls) == (30 + 2 if reuse else 2 * 30)
    assert golden_section(np.zeros(2), np.ones(2), f, rounds=0, reuse=False)[1].tolist() == [1.0, 1.0]
