"""The Gymnasium environments: API checks, determinism, vectorisation, bad input."""

import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import gfm_env
from gfm_env.env import DroopTuningEnv
from gfm_env.observation import ObservationLayout
from gfm_env.paper import J_REFERENCE, MP_RANGE


@pytest.mark.parametrize("env_id", sorted(gfm_env.ENV_IDS))
def test_checkers_pass_without_warnings(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if not env_id.endswith(f"-v{gfm_env.LATEST}"):  # Gymnasium points users of an older version on
            with pytest.warns(DeprecationWarning, match=f"out of date. You should consider upgrading to version "
                                                        f"`v{gfm_env.LATEST}`"):
                env = gym.make(env_id, render_mode="rgb_array")
        else:
            env = gym.make(env_id, render_mode="rgb_array")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    # n_events is the one source of the episode length: no TimeLimit is registered.
    assert env.spec.max_episode_steps is None


def test_versions_pin_their_model():
    """v0 and v1 run the model they were published with (preset "v1"), v2 the default; an
    explicit ``model`` still wins."""
    from gfm_env.parameters import ModelConfig, preset

    for task in ("DroopTuning", "DroopTuningRandom", "DroopTuningZonal"):
        for v in (0, 1, 2):
            env_id = f"gfm_env/{task}-v{v}"
            if env_id not in gym.registry:
                continue
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                model = gym.make(env_id).unwrapped.config.model
            assert model == (ModelConfig() if v == 2 else preset("v1")), env_id
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        assert gym.make("gfm_env/DroopTuning-v1", model="default").unwrapped.config.model == ModelConfig()


def test_v0_and_v1_rewards_are_those_published_before_v2(cross_machine_rtol):
    """Rewards of fixed-action rollouts (seed 3, actions -0.9 to 0.6) of four v0/v1 ids,
    recorded with the commit before the v2 recalibration (23f35d9) in
    tests/data/v1_rewards.json on another CPU: the same numbers to the cross-machine
    tolerance (numba compiles for the host's instruction set; bit for bit only on the CPU
    that recorded them)."""
    import json
    from pathlib import Path

    recorded = json.loads((Path(__file__).parent / "data" / "v1_rewards.json").read_text())
    for env_id, rewards in recorded.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            env = gym.make(env_id)
        env.reset(seed=3)
        got = [float(env.step(np.full(env.action_space.shape, -0.9 + 0.3 * k, dtype=np.float32))[1])
               for k in range(len(rewards))]
        np.testing.assert_allclose(got, rewards, rtol=cross_machine_rtol, atol=0, err_msg=env_id)


def test_registration_is_idempotent():
    gfm_env.register_envs()
    gfm_env.register_envs()
    assert all(env_id in gym.registry for env_id in gfm_env.ENV_IDS)


def rollout(env_id, seed, n=6, **kwargs):
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1.2, 1.2, (n, *env.action_space.shape))
    out = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(a.astype(np.float32))
        out.append((obs, r, info["J"], info["topology"], info["disturbance"], info["mp"], info["action_clipped"]))
    return out


def test_same_seed_same_rollout_different_seed_differs():
    a = rollout("gfm_env/DroopTuningRandom-v0", seed=3)
    b = rollout("gfm_env/DroopTuningRandom-v0", seed=3)
    c = rollout("gfm_env/DroopTuningRandom-v0", seed=4)
    assert repr(a) == repr(b)
    assert repr(a) != repr(c)


def test_same_rollout_in_another_process():
    code = (
        "import numpy as np, gymnasium as gym, gfm_env\n"
        "e = gym.make('gfm_env/DroopTuningRandom-v0'); e.reset(seed=3)\n"
        "a = np.random.default_rng(3).uniform(-1.2, 1.2, (6, 1))\n"
        "print(repr([float(e.step(x.astype(np.float32))[1]) for x in a]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    here = [float(step[1]) for step in rollout("gfm_env/DroopTuningRandom-v0", seed=3)[1:]]
    assert out.strip() == repr(here)


def test_reward_info_and_clipping():
    env = gym.make("gfm_env/DroopTuning-v0")
    obs, _ = env.reset(seed=0)
    layout = ObservationLayout(observe_progress=True)  # v0: the progress is shown
    assert obs[layout.progress] == 0.0 and obs[layout.J] == 0.0  # no event yet
    obs, r, term, trunc, info = env.step(np.array([2.0], dtype=np.float32))
    assert info["action_clipped"] and info["mp"] == pytest.approx(0.022)
    assert r == pytest.approx(-info["J"]) and info["stable"]
    for key in ("E_avg", "R_mean", "R_max", "F_final", "E_avg_norm", "F_final_norm", "nadir_hz", "rocof_hz_s",
                "settling_time", "topology", "disturbance"):
        assert key in info
    J = sum(w * info[f"{k}_norm"] for k, w in gfm_env.metrics.PAPER_WEIGHTS.items())
    assert info["J"] == pytest.approx(J)
    assert obs[layout.action] == 1.0 and obs[layout.J] == pytest.approx(info["J"] / J_REFERENCE, rel=1e-6)
    obs, r, *_ = env.step(np.array([-1.0], dtype=np.float32))
    assert info["mp"] != env.unwrapped._ep.history[0][-1]


def test_paper_case_2_switches_at_event_30():
    env = gym.make("gfm_env/DroopTuningSwitching-v0", case=2)
    env.reset(seed=0)
    tops = [env.step(np.zeros(1, dtype=np.float32))[4]["topology"] for _ in range(32)]
    assert tops[:30] == ["S1"] * 30 and tops[30:] == ["S4", "S4"]


def test_episode_truncates_after_n_events():
    env = gym.make("gfm_env/DroopTuning-v0", n_events=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1, dtype=np.float32))[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]


def test_random_mode_draws_only_from_np_random():
    env = DroopTuningEnv(schedule="random", disturbance="random", switch_probability=0.5)
    env.reset(seed=11)
    np.random.seed(0)
    first = [env.step(np.zeros(1, dtype=np.float32))[4]["disturbance"] for _ in range(3)]
    env.reset(seed=11)
    np.random.seed(12345)  # the global generator must not matter
    second = [env.step(np.zeros(1, dtype=np.float32))[4]["disturbance"] for _ in range(3)]
    assert first == second


def test_unstable_event_gets_the_penalty():
    from gfm_env.scenarios import DisturbanceSampler

    sampler = DisturbanceSampler(size_range=(1.5, 1.5), n_buses_range=(35, 35), trip_probability=0.0,
                                 pulse_probability=0.0)
    from gfm_env.evaluate import unstable_cost
    from gfm_env.paper import WEIGHTS

    env = DroopTuningEnv(disturbance="random", sampler=sampler, terminate_on_instability=True)
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.zeros(1, dtype=np.float32))
    # The default is the newest version's capped penalty: more than any stable event costs.
    assert not info["stable"] and r == -unstable_cost(WEIGHTS) and term and not trunc
    assert np.all(np.isfinite(obs))
    env = DroopTuningEnv(disturbance="random", sampler=sampler, penalty="constant")  # v0's charge
    env.reset(seed=0)
    assert env.step(np.zeros(1, dtype=np.float32))[1] == -100.0


def test_vector_env_equals_single_envs():
    n, seed = 5, 20
    venv = gym.make_vec("gfm_env/DroopTuningRandom-v0", num_envs=n, vectorization_mode="vector_entry_point")
    venv.reset(seed=seed)
    actions = np.random.default_rng(0).uniform(-1, 1, (3, n, 1)).astype(np.float32)
    vec = np.array([venv.step(a)[1] for a in actions])
    single = np.zeros_like(vec)
    for i in range(n):
        env = gym.make("gfm_env/DroopTuningRandom-v0")
        env.reset(seed=seed + i)
        single[:, i] = [env.step(a[i])[1] for a in actions]
    assert np.array_equal(vec, single)
    sync = gym.make_vec("gfm_env/DroopTuningRandom-v0", num_envs=n, vectorization_mode="sync")
    sync.reset(seed=seed)
    assert np.array_equal(np.array([sync.step(a)[1] for a in actions]), vec)


def test_vector_env_autoresets_next_step():
    venv = gym.make_vec("gfm_env/DroopTuning-v0", num_envs=2, vectorization_mode="vector_entry_point", n_events=2)
    venv.reset(seed=0)
    a = np.zeros((2, 1), dtype=np.float32)
    venv.step(a)
    *_, trunc, _ = venv.step(a)
    assert trunc.all()
    obs, r, term, trunc, _ = venv.step(a)
    assert np.all(r == 0) and not trunc.any() and np.all(obs[:, ObservationLayout(observe_progress=True).progress] == 0)


def test_lanes_that_only_reset_are_not_simulated(monkeypatch):
    """Next-step autoreset (RLlib's and Gymnasium's default): a lane whose episode ended is
    reset by the next step without simulating an event for it; the other lanes step on."""
    import gfm_env.env as env_module

    rows: list[int] = []
    real = env_module.score

    def counting(system, events, *args, **kwargs):
        rows.append(len(events))
        return real(system, events, *args, **kwargs)

    monkeypatch.setattr(env_module, "score", counting)
    venv = gym.make_vec("gfm_env/DroopTuning-v1", num_envs=2, vectorization_mode="vector_entry_point", n_events=2)
    venv.reset(seed=0)
    a = np.zeros((2, 1), dtype=np.float32)
    venv.step(a)
    venv.unwrapped._needs_reset[1] = True  # lane 1 ended an episode a step early
    rows.clear()
    _, r, _, _, info = venv.step(a)
    assert sum(rows) == 1 and r[1] == 0 and info["_J"].tolist() == [True, False]


def test_env_pickles_mid_episode():
    env = gym.make("gfm_env/DroopTuning-v0")
    env.reset(seed=0)
    env.step(np.array([0.3], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    assert clone.step(np.array([0.1], dtype=np.float32))[1] == env.step(np.array([0.1], dtype=np.float32))[1]


def test_mimo_env_per_gfm_gains():
    env = gym.make("gfm_env/DroopTuningMIMO-v0")
    env.reset(seed=0)
    a = np.linspace(-1, 1, 35).astype(np.float32)
    obs, r, _, _, info = env.step(a)
    layout = ObservationLayout(n_actions=35, observe_progress=True)
    assert obs.shape == (layout.size,) and np.allclose(obs[layout.action], a)
    assert (info["mp_per_gfm"].min(), info["mp_per_gfm"].max()) == pytest.approx(MP_RANGE)


def test_render_rgb_array():
    env = gym.make("gfm_env/DroopTuning-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(1, dtype=np.float32))
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8 and img.std() > 0


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: gym.make("gfm_env/DroopTuningSwitching-v0", case=7), "case must be one of"),
        (lambda: gym.make("gfm_env/DroopTuning-v0", topology="S9"), "topology must be one of"),
        (lambda: gym.make("gfm_env/DroopTuning-v0", n_events=-5), "n_events"),
        (lambda: gym.make("gfm_env/DroopTuning-v0", mp_range=(0.02, 0.01)), "mp_range"),
        (lambda: gym.make("gfm_env/DroopTuning-v0", schedule="weekly"), "schedule"),
        (lambda: gym.make("gfm_env/DroopTuning-v0", speed=3), "unknown argument"),
        (lambda: DroopTuningEnv(render_mode="human"), "render_mode"),
    ],
)
def test_bad_arguments(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_bad_actions():
    env = gym.make("gfm_env/DroopTuning-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan], dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, dtype=np.float32))


def test_event_normalisation_falls_back_where_the_baseline_run_is_unstable():
    """An event the baseline gain does not survive (found at step 141 of seed 0) is
    normalised by the scenario references instead of raising."""
    from gfm_env.evaluate import event_references, reference_terms
    from gfm_env.metrics import CostSpec
    from gfm_env.scenarios import Disturbance, LineTrip, LoadChange, default_disturbance
    from gfm_env.simulator import get_system

    buses = (17, 20, 21, 23, 24, 25, 26, 27, 28, 29, 33, 39, 40, 41, 42, 44, 46, 48, 49, 50, 52, 53, 56, 59, 60, 64,
             68)
    bad = Disturbance(loads=(LoadChange(0.1402105900073452, buses=buses, t_off=5.0),), trips=(LineTrip("17-36"),))
    fine = Disturbance(loads=(LoadChange(0.1, buses=(20, 21), t_off=5.0),))
    system = get_system("S4")
    refs, fallback = event_references(system, [bad, fine], CostSpec())
    assert fallback.tolist() == [True, False]
    assert refs[0] == reference_terms("S4", system.config, default_disturbance(), CostSpec())
    assert refs[1] == reference_terms("S4", system.config, fine, CostSpec())  # the event's own, as before

    env = gym.make("gfm_env/DroopTuning-v0", topology="S4", disturbance="random", normalise="event")
    env.reset(seed=0)
    env.unwrapped._ep._event = lambda i, topology: bad  # the env draws this event next
    action = np.array([2 * (0.005 - MP_RANGE[0]) / (MP_RANGE[1] - MP_RANGE[0]) - 1], np.float32)  # mp = 0.005
    _, reward, _, _, info = env.step(action)
    assert info["ref_fallback"] and info["stable"] and np.isfinite(reward) and info["mp"] == pytest.approx(0.005)


@pytest.mark.slow
def test_event_normalisation_on_5000_random_events():
    """About 80 s: every one of 5,000 random events gets finite, positive references."""
    from gfm_env.evaluate import event_references
    from gfm_env.metrics import CostSpec
    from gfm_env.observation import TOPOLOGY_NAMES
    from gfm_env.scenarios import DisturbanceSampler
    from gfm_env.simulator import get_system

    rng = np.random.default_rng(2026)
    sampler = DisturbanceSampler()
    topologies = [TOPOLOGY_NAMES[i] for i in rng.integers(4, size=5000)]
    n_fallback = 0
    for topology in TOPOLOGY_NAMES:
        events = [sampler.sample(rng, topology) for t in topologies if t == topology]
        refs, fallback = event_references(get_system(topology), events, CostSpec())
        values = np.array([[r[k] for k in ("E_avg", "R_mean", "R_max", "F_final")] for r in refs])
        assert np.all(np.isfinite(values)) and np.all(values > 0)
        n_fallback += int(fallback.sum())
    print(f"{n_fallback} of 5000 random events fell back to the scenario references")
    assert n_fallback < 500  # a few per cent of random events destabilise the baseline gain


@pytest.mark.parametrize("context", ["fork", "spawn", "forkserver"])
def test_async_vector_env_after_the_parent_simulated(context):
    from gfm_env.simulator import get_system, simulate

    simulate(get_system("S1"), None, np.array([0.01, 0.02]))  # the parent has started the kernel's threads
    venv = gym.make_vec("gfm_env/DroopTuning-v0", num_envs=2, vectorization_mode="async",
                        vector_kwargs={"context": context})
    try:
        venv.reset(seed=0)
        _, r, *_ = venv.step(np.zeros((2, 1), dtype=np.float32))
    finally:
        venv.close()
    single = gym.make("gfm_env/DroopTuning-v0")
    single.reset(seed=0)
    assert np.all(r == single.step(np.zeros(1, np.float32))[1])
