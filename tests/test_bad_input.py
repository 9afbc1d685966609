"""Every bad-input promise a docstring makes: a clear error naming the parameter.

The env arguments are in tests/test_config.py; the simulator's window, gain and engine
checks in tests/test_simulator.py. This file holds the rest, one case per promise.
"""

import gymnasium as gym
import numpy as np
import pytest

import gfm_env  # noqa: F401
from agents import AdaptiveRelayESC, Oracle, PerturbationESC, RelayESC
from agents.base import Agent, unpack
from gfm_env.case68 import load_case68
from gfm_env.devices import ModelConfig
from gfm_env.env import DroopTuningVectorEnv
from gfm_env.evaluate import reference_terms, score
from gfm_env.experiments.sweep import sweep_gains
from gfm_env.experiments.training import env_kwargs_of, train
from gfm_env.metrics import CostSpec, cost_terms, standard_metrics
from gfm_env.observation import ObservationLayout
from gfm_env.scenarios import Disturbance, DisturbanceSampler, LineTrip, LoadChange, topology_schedule
from gfm_env.simulator import get_system, simulate


@pytest.mark.parametrize(
    "call, match",
    [
        # scenarios
        (lambda: LoadChange(float("nan")), "LoadChange size must be finite"),
        (lambda: LoadChange(0.1, unit="MW"), "LoadChange unit"),
        (lambda: LoadChange(0.1, t_on=-1.0), "LoadChange t_on"),
        (lambda: LoadChange(0.1, buses=()), "LoadChange buses must be None"),
        (lambda: Disturbance(loads=(LineTrip("26-28"),)), "Disturbance loads must hold LoadChange"),
        (lambda: Disturbance(trips=(LoadChange(0.1),)), "Disturbance trips must hold LineTrip"),
        (lambda: topology_schedule(4), "case must be one of"),
        (lambda: topology_schedule(1, 0), "n_events must be a positive integer"),
        (lambda: DisturbanceSampler(size_range=(0.2, 0.1)), "size_range"),
        (lambda: DisturbanceSampler(n_buses_range=(0, 3)), "n_buses_range"),
        (lambda: DisturbanceSampler(pulse_probability=-0.1), "pulse_probability"),
        (lambda: DisturbanceSampler(t_off=float("nan")), "t_off must be a finite removal time"),
        (lambda: DisturbanceSampler(trippable=("26-99",)), "trippable: branch"),
        # the cost and the model, refused when the env is made (they failed at the first step before)
        (lambda: CostSpec(weights={"E_avg": float("nan"), "R_mean": 1.0, "R_max": 1.0, "F_final": 1.0}),
         r"weights\['E_avg'\] must be a finite number >= 0"),
        (lambda: CostSpec(weights={"E_avg": -1.0, "R_mean": 1.0, "R_max": 1.0, "F_final": 1.0}), "weights"),
        (lambda: CostSpec(weights=dict.fromkeys(("E_avg", "R_mean", "R_max", "F_final"), 0.0)), "must not all be 0"),
        (lambda: CostSpec(v_inertia=0.0), "v_inertia must be finite and > 0"),
        (lambda: CostSpec(final_fraction=1.5), r"final_fraction must be in \(0, 1\]"),
        (lambda: gym.make("gfm_env/DroopTuning-v3", model={"sizing": {"dispatch": 5.0}}),
         "sizing.dispatch=5.0 must be below gfm.Pmax"),
        (lambda: gym.make("gfm_env/DroopTuning-v3", model={"sizing": {"rating_factor": 1e6}}),
         "model: no equilibrium with these settings"),
        (lambda: gym.make("gfm_env/DroopTuning-v3", cost={"weights": {"E_avg": float("inf"), "R_mean": 1.0,
                                                                      "R_max": 1.0, "F_final": 1.0}}),
         r"cost: weights\['E_avg'\]"),
        (lambda: gym.make("gfm_env/DroopTuning-v3", t_end=1e6), "t_end must be longer than"),
        # the case tables
        (lambda: load_case68().branch_index("26-99"), "not in the 68-bus case"),
        (lambda: load_case68().check_bus(99, "LoadChange buses"), r"LoadChange buses=99 is not a bus"),
        # disturbances against the system
        (lambda: simulate(get_system("S1"), Disturbance(loads=(LoadChange(0.1, buses=(1,)),))),
         r"LoadChange buses \[1\] have no load"),
        (lambda: simulate(get_system("S1"), Disturbance(loads=(LoadChange(0.1, buses=(99,)),))), "not a bus"),
        (lambda: simulate(get_system("S1"), Disturbance(trips=(LineTrip("26-99"),))), "not in the 68-bus case"),
        (lambda: simulate(get_system("S1"), "pulse"), "disturbance must be a Disturbance"),
        (lambda: simulate(get_system("S1"), [], 0.01), "non-empty sequence"),
        (lambda: simulate(get_system("S1"), [None, None], np.array([0.01, 0.01, 0.01])), "batch mismatch"),
        (lambda: simulate(get_system("S1"), None, 0.01, dt_out=0.0), "dt_out"),
        (lambda: simulate(get_system("S1"), None, 0.01, rtol=2.0), "rtol and atol"),
        (lambda: simulate(get_system("S1"), None, 0.01, fixed_step=-1.0), "fixed_step"),
        (lambda: simulate(get_system("S1"), None, 0.01, record="all"), "record"),
        # metrics and scoring
        (lambda: cost_terms(np.ones(2), 0.01), "at least 3 samples"),
        (lambda: cost_terms(np.ones(10), 0.01, final_fraction=0.0), "final_fraction"),
        (lambda: standard_metrics(np.ones(10), 0.01, rocof_window=1.0), "rocof_window"),
        (lambda: reference_terms("S1", ModelConfig(), Disturbance(), CostSpec()), "has no reference terms"),
        (lambda: score(get_system("S1"), None, np.array([0.01, 0.02]), refs=[{}]), "refs must hold one dict"),
        # the observation layout
        (lambda: ObservationLayout.infer(9), "fits no DroopTuning layout"),
        (lambda: ObservationLayout().unpack(np.zeros(11)), "observation must have 6 values"),
        (lambda: unpack(np.zeros((2, 9))), "fits no DroopTuning layout"),
        # the vector env
        (lambda: DroopTuningVectorEnv(num_envs=0), "num_envs must be a positive integer"),
        (lambda: DroopTuningVectorEnv(num_envs=2, render_mode="rgb_array"), "does not render"),
        (lambda: DroopTuningVectorEnv(num_envs=2).reset(seed=[1, 2, 3]), "seed must be an int or 2 ints"),
        # agents
        (lambda: Agent(mp_range=(0.02, 0.01)), "mp_range"),
        (lambda: RelayESC(d_lim=-1), "d_lim"),
        (lambda: AdaptiveRelayESC(shrink=0.0), "shrink"),
        (lambda: PerturbationESC(period=2), "period"),
        (lambda: PerturbationESC(x0=1.0), "x0"),
        (lambda: Oracle({"S1": 0.01}), "missing"),
        # jobs
        (lambda: sweep_gains(0.0), "step must be in"),
        (lambda: env_kwargs_of("gfm_env/Nope-v0"), "env_id must be one of"),
        (lambda: train("ppo", "gfm_env/DroopTuning-v0", timesteps=0), "timesteps must be a positive integer"),
    ],
)
def test_bad_input_gets_a_clear_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_vector_env_actions_are_checked():
    venv = gym.make_vec("gfm_env/DroopTuning-v0", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="action must have shape"):
        venv.step(np.zeros((3, 1), dtype=np.float32))
    with pytest.raises(ValueError, match="action must be finite"):
        venv.step(np.array([[0.0], [np.inf]], dtype=np.float32))
