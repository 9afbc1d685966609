"""Agents: the relay ESC on analytic functions, on the env, and through SB3's evaluate_policy."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

import gfm_env  # noqa: F401
from agents import AdaptiveRelayESC, FixedGain, Oracle, PerturbationESC, RelayESC
from gfm_env.observation import ObservationLayout
from gfm_env.paper import MP_RANGE, REFERENCE_MP

LO, HI = MP_RANGE
LAYOUT = ObservationLayout()


def drive(agent, cost, n=60, shift_at=None, cost_after=None):
    """Run an agent on J = cost(mp) (a pure function); returns the gains applied."""
    obs = np.zeros(LAYOUT.size, dtype=np.float32)
    gains = []
    for t in range(n):
        a, _ = agent.predict(obs)
        mp = LO + 0.5 * (float(a[0]) + 1) * (HI - LO)
        gains.append(mp)
        f = cost_after if shift_at is not None and t >= shift_at else cost
        obs = LAYOUT.pack(a, f(mp), np.zeros(4), (t + 1) / n, "S1")
    return np.array(gains)


def parabola(opt):
    return lambda mp: 10 + 1e5 * (mp - opt) ** 2


def test_relay_converges_into_the_k_band_and_oscillates_with_its_step():
    K = 0.1 * (HI - LO)
    gains = drive(RelayESC(), parabola(0.0112))
    tail = gains[20:]
    assert np.all(np.abs(tail - 0.0112) <= 2 * K + 1e-12)
    steps = np.abs(np.diff(tail))
    assert np.allclose(steps, K)  # every move is exactly K
    assert 2 * K - 1e-9 <= np.ptp(tail) <= 3 * K + 1e-9  # the relay's limit cycle spans 2-3 steps


def test_relay_respects_dwell_and_bounds():
    agent = RelayESC(d_lim=3, x0=0.006)
    gains = drive(agent, parabola(0.0112))
    direction = np.sign(np.diff(gains))
    runs = np.diff(np.flatnonzero(np.diff(direction) != 0))
    assert runs.min() >= 3  # never turns before the dwell has passed
    edge = drive(RelayESC(x0=0.021), parabola(0.05))  # optimum beyond the range
    assert edge.max() <= HI + 1e-12 and edge[-1] == pytest.approx(HI)


def test_relay_at_a_bound_stays_there_with_a_flat_cost():
    gains = drive(RelayESC(x0=HI), parabola(0.05))
    assert np.allclose(gains, HI)  # documented: clipped, g = 0, the relay never turns


def test_relay_retracks_a_shifted_optimum():
    K = 0.1 * (HI - LO)
    gains = drive(RelayESC(), parabola(0.008), n=80, shift_at=30, cost_after=parabola(0.016))
    assert np.all(np.abs(gains[15:30] - 0.008) <= 2 * K + 1e-12)
    assert np.all(np.abs(gains[50:] - 0.016) <= 2 * K + 1e-12)


def test_adaptive_relay_shrinks_the_cycle_and_retracks():
    plain = drive(RelayESC(), parabola(0.0112))[30:]
    adaptive = drive(AdaptiveRelayESC(), parabola(0.0112))[30:]
    assert np.ptp(adaptive) < 0.5 * np.ptp(plain)
    moved = drive(AdaptiveRelayESC(), parabola(0.008), n=90, shift_at=30, cost_after=parabola(0.016))
    assert abs(np.mean(moved[-10:]) - 0.016) < 0.002


def test_perturbation_esc_moves_towards_the_optimum():
    gains = drive(PerturbationESC(gain=0.05), parabola(0.0112), n=120)
    assert abs(np.mean(gains[-12:]) - 0.0112) < abs(gains[0] - 0.0112) / 2


def test_relay_beats_the_heuristic_gain_on_the_env():
    costs = {}
    for name, agent in {"relay": RelayESC(), "fixed": FixedGain(REFERENCE_MP)}.items():
        env = gym.make("gfm_env/DroopTuning-v0", n_events=25)
        obs, _ = env.reset(seed=0)
        J = []
        for _ in range(25):
            a, _ = agent.predict(obs)
            obs, r, *_ = env.step(a)
            J.append(-r)
        costs[name] = np.mean(J)
    assert costs["relay"] < costs["fixed"]


@pytest.mark.parametrize("agent", [RelayESC(), AdaptiveRelayESC(), PerturbationESC(), FixedGain(0.011),
                                   Oracle({"S1": 0.013, "S2": 0.0135, "S3": 0.0145, "S4": 0.019})])
def test_evaluate_policy_accepts_every_agent(agent):
    kwargs = {"n_events": 3, "observe_topology": True}
    venv = make_vec_env("gfm_env/DroopTuningSwitching-v0", n_envs=2, seed=0, env_kwargs=kwargs)
    mean, std = evaluate_policy(agent, venv, n_eval_episodes=2)
    assert np.isfinite(mean) and mean < 0


def test_oracle_needs_the_topology():
    env = gym.make("gfm_env/DroopTuning-v0")
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="observe_topology"):
        Oracle({"S1": 0.01, "S2": 0.01, "S3": 0.01, "S4": 0.01}).predict(obs)


def test_bad_agent_arguments():
    with pytest.raises(ValueError, match="x0"):
        RelayESC(x0=0.5)
    with pytest.raises(ValueError, match="step_fraction"):
        RelayESC(step_fraction=0.0)
    with pytest.raises(ValueError, match="mp must be"):
        FixedGain(-1.0)
    with pytest.raises(ValueError, match="missing"):
        Oracle({"S1": 0.01})
