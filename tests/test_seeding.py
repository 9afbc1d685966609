"""Gymnasium's and SB3's seeding contracts in the batched vector env, against their own vector envs.

``reset(seed=None)`` continues each sub-environment's generator (Gymnasium's ``Env.reset``
contract), so a vector env seeded once gives the same later episodes on a rerun; SB3's
``VecEnv.seed`` seeds the next reset only. Each test runs the same actions through our
batched env and through ``SyncVectorEnv`` (or ``DummyVecEnv``) of single envs.
"""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.sb3 import BatchedVecEnv

IDS = ["gfm_env/DroopTuningRandom-v3", "gfm_env/DroopTuningSwitching-v3", "gfm_env/DroopTuningRandom-v2"]
N, EVENTS = 3, 3


def episodes(venv, seeds, rounds, rng):
    """Observations and rewards of ``rounds`` episodes: reset with ``seeds[k]`` (None: continue), then EVENTS steps."""
    out = []
    for k in range(rounds):
        obs, _ = venv.reset(seed=seeds[k])
        rows = [obs]
        for _ in range(EVENTS):
            obs, r, *_ = venv.step(rng.uniform(-1, 1, (N, 1)).astype(np.float32))
            rows += [obs, r]
        out.append(rows)
    return out


@pytest.mark.parametrize("env_id", IDS)
def test_reset_without_a_seed_continues_like_sync_vector_env(env_id):
    kw = {"n_events": EVENTS}
    ours = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", **kw)
    sync = gym.vector.SyncVectorEnv([lambda: gym.make(env_id, **kw) for _ in range(N)])
    seeds = [7, None, None, [1, None, 9]]
    a = episodes(ours, seeds, len(seeds), np.random.default_rng(0))
    b = episodes(sync, seeds, len(seeds), np.random.default_rng(0))
    for ra, rb in zip(a, b):
        for x, y in zip(ra, rb):
            assert np.array_equal(x, y)
    # and a rerun from the same first seed gives the same later episodes
    again = episodes(gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", **kw), seeds,
                     len(seeds), np.random.default_rng(0))
    assert all(np.array_equal(x, y) for ra, rb in zip(a, again) for x, y in zip(ra, rb))


def test_get_attr_set_attr_and_call_answer_per_environment():
    env_id = "gfm_env/DroopTuningRandom-v3"
    ours = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point").unwrapped
    sync = gym.vector.SyncVectorEnv([lambda: gym.make(env_id) for _ in range(N)])
    ours.reset(seed=3)
    sync.reset(seed=3)
    for name in ("action_space", "observation_space", "render_mode", "metadata"):
        assert ours.get_attr(name) == sync.get_attr(name), name
    assert [g.bit_generator.state for g in ours.get_attr("np_random")] == \
        [g.bit_generator.state for g in sync.get_attr("np_random")]
    assert ours.get_attr("config") == sync.get_attr("config")
    assert ours.call("render") == sync.call("render") == (None,) * N
    ours.set_attr("np_random", [np.random.default_rng(5)] * N)
    fresh = np.random.default_rng(5).bit_generator.state
    assert all(g.bit_generator.state == fresh for g in ours.get_attr("np_random"))
    with pytest.raises(AttributeError, match="no_such"):
        ours.get_attr("no_such")
    with pytest.raises(AttributeError, match="only 'np_random'"):
        ours.set_attr("config", None)


def test_sb3_adapter_seeds_like_dummy_vec_env_and_evaluations_repeat():
    """``seed()`` once, then every reset continues: two evaluation rounds equal DummyVecEnv's,
    and a fresh adapter seeded the same repeats them (EvalCallback's best model is reproducible)."""
    from stable_baselines3.common.evaluation import evaluate_policy

    from agents import RelayESC

    env_id, kw = "gfm_env/DroopTuningRandom-v3", {"n_events": EVENTS}

    def rounds(venv):
        venv.seed(11)
        return [evaluate_policy(RelayESC(), venv, n_eval_episodes=N, return_episode_rewards=True,
                                warn=False)[0] for _ in range(2)]

    ours = rounds(BatchedVecEnv(N, **gym.spec(env_id).kwargs, **kw))
    dummy = rounds(DummyVecEnv([lambda: gym.make(env_id, **kw) for _ in range(N)]))
    assert ours == dummy and ours[0] != ours[1]  # the second round continues: other events
    assert rounds(BatchedVecEnv(N, **gym.spec(env_id).kwargs, **kw)) == ours
    venv = BatchedVecEnv(N, **gym.spec(env_id).kwargs, **kw)
    assert venv.get_attr("render_mode") == [None] * N and venv.get_attr("config", indices=[1]) == \
        [venv.venv.config]
    assert venv.env_method("render", indices=0) == [None]
