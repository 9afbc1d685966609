"""SB3 baselines: tiny training runs, and resuming that never trusts a broken or foreign file."""

import numpy as np
import pytest

from gfm_env.experiments.training import ALGOS, checkpoints, load_hyperparams, train
from gfm_env.observation import ObservationLayout
from gfm_env.provenance import read_sidecar, status

TINY = {"n_envs": 2, "eval_freq": 0, "progress": False, "n_events": 10, "checkpoint_every": 10}


def _monitor_rows(folder):
    """The episode rows of monitor.csv (after its JSON comment and header lines)."""
    return (folder / "monitor.csv").read_text().splitlines()[2:]


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_tiny_run_resumes_from_its_checkpoints(algo, tmp_path):
    hp = {"n_steps": 10, "batch_size": 20} if algo == "ppo" else {"learning_starts": 10}
    final = train(algo, "gfm_env/DroopTuning-v1", timesteps=40, seed=0, out_dir=tmp_path, hyperparams=hp, **TINY)
    assert status(final) == "ok" and read_sidecar(final)["stamp"]["budget_events"] == 40
    found = checkpoints(tmp_path / "checkpoints")
    assert [e for e, _ in found] == [10, 20, 30, 40]  # every 10 events (5 vector steps of 2 envs)
    if algo == "sac":  # the replay buffer is saved, and sealed, with each checkpoint
        for events, _ in found:
            assert status(tmp_path / "checkpoints" / f"sac_replay_buffer_{events}_steps.pkl") == "ok"
    logged = _monitor_rows(tmp_path)
    assert len(logged) == 4  # 40 events = 4 episodes of 10

    # A finished run is not retrained.
    before = final.stat().st_mtime_ns
    assert train(algo, "gfm_env/DroopTuning-v1", timesteps=40, seed=0, out_dir=tmp_path, hyperparams=hp,
                 **TINY) == final
    assert final.stat().st_mtime_ns == before

    # A larger budget resumes; the newest checkpoint is truncated, so it falls back to the one at 30
    # events, cuts the monitor back to it (the 2 episodes done by then) and appends to it.
    newest = found[-1][1]
    newest.write_bytes(newest.read_bytes()[:100])
    train(algo, "gfm_env/DroopTuning-v1", timesteps=60, seed=0, out_dir=tmp_path, hyperparams=hp, **TINY)
    model = ALGOS[algo].load(final, device="cpu")
    assert model.num_timesteps >= 60  # PPO rounds up to whole 20-event rollouts
    after = _monitor_rows(tmp_path)
    per_env = (model.num_timesteps - 30) // 2  # events each env ran after the resume (which resets the envs)
    assert after[:2] == logged[:2] and len(after) == 2 + 2 * (per_env // 10)
    action, _ = model.predict(np.zeros((1, ObservationLayout().size), dtype=np.float32), deterministic=True)
    assert action.shape == (1, 1)


def test_other_settings_start_afresh(tmp_path):
    hp = {"n_steps": 10, "batch_size": 20}
    train("ppo", "gfm_env/DroopTuning-v1", timesteps=20, seed=0, out_dir=tmp_path, hyperparams=hp, **TINY)
    train("ppo", "gfm_env/DroopTuning-v1", timesteps=20, seed=1, out_dir=tmp_path, hyperparams=hp, **TINY)
    assert read_sidecar(tmp_path / "final.zip")["stamp"]["seed"] == 1
    assert (tmp_path / "checkpoints" / "stale" / "ppo_20_steps.zip").exists()  # the seed-0 run's, set aside
    assert [e for e, _ in checkpoints(tmp_path / "checkpoints")] == [10, 20]


def test_hyperparameters_keyed_by_env_id():
    assert load_hyperparams("td3", "gfm_env/DroopTuningRandom-v1")["noise_type"] == "normal"
    with pytest.raises(ValueError, match="algo"):
        load_hyperparams("dqn", "gfm_env/DroopTuning-v0")
    with pytest.raises(ValueError, match="no ppo hyperparameters"):
        load_hyperparams("ppo", "gfm_env/NotAnEnv-v0")


@pytest.mark.parametrize("algo", sorted(ALGOS))
def test_every_registered_id_has_a_zoo_entry_with_n_timesteps(algo):
    import gfm_env

    for env_id in gfm_env.ENV_IDS:
        hp = load_hyperparams(algo, env_id)
        assert isinstance(hp["n_timesteps"], int) and hp["n_timesteps"] > 0
        assert hp["policy"] == "MlpPolicy" and hp["n_envs"] > 0
