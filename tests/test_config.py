"""Strict configuration at gym.make: types, dicts and presets, the EnvSpec JSON round trip,
one source for the episode length."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec

import gfm_env  # noqa: F401  (registers the ids)
from gfm_env.config import EnvConfig, make_config
from gfm_env.devices import GFMSizing, ModelConfig, REGFMA1Params, preset
from gfm_env.metrics import CostSpec
from gfm_env.scenarios import DisturbanceSampler


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"terminate_on_instability": "False"}, TypeError, "terminate_on_instability must be a bool"),
        ({"per_gfm": "no"}, TypeError, "per_gfm must be a bool"),
        ({"observe_topology": 1}, TypeError, "observe_topology must be a bool"),
        ({"n_events": 60.0}, TypeError, "n_events must be an int"),
        ({"n_events": True}, TypeError, "n_events must be an int"),
        ({"case": "2"}, TypeError, "case must be an int"),
        ({"t_end": "10"}, TypeError, "t_end must be a real number"),
        ({"unstable_penalty": None}, TypeError, "unstable_penalty must be a real number"),
        ({"mp_range": (0.003,)}, TypeError, "mp_range must be a tuple of 2"),
        ({"topology": 1}, TypeError, "topology must be a str"),
        ({"schedule": "weekly"}, ValueError, "schedule must be one of"),
        ({"normalise": "episode"}, ValueError, "normalise must be one of"),
        ({"model": "nope"}, ValueError, "model must be a ModelConfig, a dict or a preset name"),
        ({"model": 3}, TypeError, "model must be a ModelConfig or a dict"),
        ({"model": {"gfm": {"Xe": "0.1"}}}, TypeError, r"model\.gfm\.Xe must be a real number"),
        ({"model": {"gfm": {"p_limiter": "yes"}}}, TypeError, r"model\.gfm\.p_limiter must be a bool"),
        ({"model": {"gfm": {"Xx": 0.1}}}, ValueError, r"model\.gfm has unknown field"),
        ({"model": {"inertia_scale": -1.0}}, ValueError, "inertia_scale"),
        ({"model": {"sizing": {"rebalance_sg": 0}}}, TypeError, r"model\.sizing\.rebalance_sg must be a bool"),
        ({"cost": "paper"}, TypeError, "cost must be a CostSpec or a dict"),
        ({"cost": {"weights": {"E_avg": 1.0}}}, ValueError, "weights must have exactly the keys"),
        ({"cost": {"signal": "sg"}}, ValueError, r"cost\.signal must be one of"),
        ({"sampler": {"size_range": [0.1]}}, TypeError, r"sampler\.size_range must be a tuple of 2"),
        ({"sampler": {"trip_probability": 2.0}}, ValueError, "trip_probability"),
        ({"sampler": {"n_buses": 3}}, ValueError, r"sampler has unknown field"),
        ({"t_end": 0.05}, ValueError, "t_end must be longer than the 0.5-s RoCoF window and at most 600.0 s"),
        ({"t_end": 0.5}, ValueError, "RoCoF window"),
        ({"unstable_penalty": float("inf")}, ValueError, "unstable_penalty"),
        ({"switch_probability": 1.5}, ValueError, "switch_probability"),
        ({"speed": 3}, ValueError, "unknown argument"),
    ],
)
def test_misfits_raise_at_construction_naming_the_argument(kwargs, error, match):
    with pytest.raises(error, match=match):
        gym.make("gfm_env/DroopTuning-v0", **kwargs)
    with pytest.raises(error, match=match):  # the vector entry point checks the same way
        gym.make_vec("gfm_env/DroopTuning-v0", num_envs=2, vectorization_mode="vector_entry_point", **kwargs)


def test_model_accepts_config_preset_name_or_dict():
    by_name = make_config(model="bare").model
    assert by_name == preset("bare")
    by_dict = make_config(model={"gfm": {"Xe": 0.1, "mp": [0.01, 0.02]}, "sizing": {"dispatch": 0.4},
                                 "inertia_scale": 0.4}).model
    assert by_dict == ModelConfig(gfm=REGFMA1Params(Xe=0.1, mp=(0.01, 0.02)), sizing=GFMSizing(dispatch=0.4),
                                  inertia_scale=0.4)
    assert make_config(model=ModelConfig()).model == ModelConfig()


def test_cost_and_sampler_accept_dicts_and_numpy_scalars():
    cfg = make_config(cost={"signal": "gfm"}, sampler={"size_range": [0.1, 0.2], "n_buses_range": [2, 5]},
                      n_events=np.int64(5), per_gfm=np.bool_(False), mp_range=np.array([0.004, 0.02]))
    assert cfg.cost == CostSpec(signal="gfm")
    assert cfg.sampler == DisturbanceSampler(size_range=(0.1, 0.2), n_buses_range=(2, 5))
    assert cfg.mp_range == (0.004, 0.02) and cfg.n_events == 5
    assert make_config(cost={}).cost == CostSpec()  # an empty dict is the default spec


@pytest.mark.parametrize("env_id", sorted(gfm_env.ENV_IDS))
def test_env_spec_json_round_trip_rebuilds_the_same_env(env_id):
    env = gym.make(env_id, n_events=3, model=ModelConfig(inertia_scale=0.35, gfm=REGFMA1Params(Xe=0.1)),
                   cost=CostSpec(signal="gfm"), sampler=DisturbanceSampler(size_range=(0.05, 0.1)),
                   mp_range=(0.004, 0.02))
    clone = gym.make(EnvSpec.from_json(env.spec.to_json()))
    assert clone.unwrapped.config == env.unwrapped.config
    assert isinstance(clone.unwrapped.config.model, ModelConfig)
    a = np.full(env.action_space.shape, 0.2, dtype=np.float32)
    env.reset(seed=5)
    clone.reset(seed=5)
    assert clone.step(a)[1] == env.step(a)[1]


def test_n_events_alone_sets_the_episode_length():
    env = gym.make("gfm_env/DroopTuning-v0", n_events=100, t_end=1.0)
    env.reset(seed=0)
    a = np.zeros(1, dtype=np.float32)
    steps, done = 0, False
    while not done:
        *_, terminated, truncated, _ = env.step(a)
        steps += 1
        done = terminated or truncated
    assert steps == 100 and truncated and not terminated
    venv = gym.make_vec("gfm_env/DroopTuning-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        n_events=70, t_end=1.0)
    venv.reset(seed=0)
    ends = [venv.step(np.zeros((2, 1), np.float32))[3].any() for _ in range(70)]
    assert ends == [False] * 69 + [True]


def test_config_rejects_types_directly():
    with pytest.raises(TypeError, match="per_gfm must be a bool"):
        EnvConfig(per_gfm="no")
    with pytest.raises(TypeError, match="model must be"):
        EnvConfig(model={"inertia_scale": 0.3})  # dicts are make_config's job; the dataclass wants the type
