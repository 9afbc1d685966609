"""SB3 baselines: tiny training runs, and resuming that never trusts a broken or foreign file."""

import json

import numpy as np
import pytest

from gfm_env.experiments.training import ALGOS, checkpoints, load_hyperparams, train
from gfm_env.observation import ObservationLayout
from gfm_env.provenance import read_sidecar, sidecar, status

TINY = {"n_envs": 2, "eval_freq": 0, "progress": False, "n_events": 10, "checkpoint_every": 10}


def _monitor_rows(folder):
    """The episode rows of monitor.csv (after its JSON comment and header lines)."""
    return (folder / "monitor.csv").read_text().splitlines()[2:]


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_tiny_run_resumes_from_its_checkpoints(algo, tmp_path):
    hp = {"n_steps": 10, "batch_size": 20} if algo == "ppo" else {"learning_starts": 10}
    run = tmp_path / "run"
    final = train(algo, "gfm_env/DroopTuning-v1", timesteps=60, seed=0, out_dir=run, hyperparams=hp, **TINY)
    record = read_sidecar(final)
    assert status(final) == "ok" and record["stamp"]["budget_events"] == 60 and record["events"] == 60
    updates = record["updates"]
    assert updates == ALGOS[algo].load(final, device="cpu")._n_updates > 0
    found = checkpoints(run / "checkpoints")
    # The untrained policy at 0, then at the start of a rollout once 10 more events are done:
    # PPO's rollouts are 20 events (10 steps x 2 envs), SAC's one vector step (2 events).
    assert [e for e, _ in found] == ([0, 20, 40] if algo == "ppo" else [0, 10, 20, 30, 40, 50])
    if algo == "sac":  # the replay buffer is saved, and sealed, with each checkpoint
        for events, _ in found:
            assert status(run / "checkpoints" / f"sac_replay_buffer_{events}_steps.pkl") == "ok"
    logged = _monitor_rows(run)
    assert len(logged) == 6  # 60 events = 6 episodes of 10

    # A finished run is not retrained.
    before = final.stat().st_mtime_ns
    assert train(algo, "gfm_env/DroopTuning-v1", timesteps=60, seed=0, out_dir=run, hyperparams=hp, **TINY) == final
    assert final.stat().st_mtime_ns == before

    # Killed between the last checkpoint and the final save (here: the final model truncated):
    # the resume trains the remaining updates, and the sealed model has an uninterrupted run's count.
    final.write_bytes(final.read_bytes()[:100])
    train(algo, "gfm_env/DroopTuning-v1", timesteps=60, seed=0, out_dir=run, hyperparams=hp, **TINY)
    assert status(final) == "ok" and read_sidecar(final)["updates"] == updates
    assert ALGOS[algo].load(final, device="cpu")._n_updates == updates

    # A larger budget resumes; the newest checkpoint is truncated, so it falls back to the one
    # before, cuts the monitor back to it and appends to it; it ends with the update count of
    # an uninterrupted run of that budget.
    newest, previous = found[-1][1], found[-2][1]
    kept = read_sidecar(previous)["monitor_lines"] - 2  # the episode rows logged by then
    newest.write_bytes(newest.read_bytes()[:100])
    train(algo, "gfm_env/DroopTuning-v1", timesteps=80, seed=0, out_dir=run, hyperparams=hp, **TINY)
    model = ALGOS[algo].load(final, device="cpu")
    assert model.num_timesteps == 80
    after = _monitor_rows(run)
    assert after[:kept] == logged[:kept] and len(after) > kept
    fresh = train(algo, "gfm_env/DroopTuning-v1", timesteps=80, seed=0, out_dir=tmp_path / "fresh", hyperparams=hp,
                  **TINY)
    assert model._n_updates == read_sidecar(fresh)["updates"] == read_sidecar(final)["updates"]
    action, _ = model.predict(np.zeros((1, ObservationLayout(observe_progress=True).size), dtype=np.float32),
                              deterministic=True)
    assert action.shape == (1, 1)


def test_a_damaged_checkpoint_of_a_finished_run_is_named_and_redone(tmp_path, caplog):
    """A learning-curve point that no longer matches its seal is retrained from the last
    intact checkpoint before it, with a warning naming it; the final model is redone too."""
    import logging

    hp = {"n_steps": 10, "batch_size": 20}
    final = train("ppo", "gfm_env/DroopTuning-v1", timesteps=60, seed=0, out_dir=tmp_path, hyperparams=hp, **TINY)
    _, first, second = (p for _, p in checkpoints(tmp_path / "checkpoints"))
    second.write_bytes(second.read_bytes()[:100])
    with caplog.at_level(logging.WARNING):
        train("ppo", "gfm_env/DroopTuning-v1", timesteps=60, seed=0, out_dir=tmp_path, hyperparams=hp, **TINY)
    assert second.name in caplog.text
    assert status(second) == "ok" and status(final) == "ok" and status(first) == "ok"
    assert (tmp_path / "checkpoints" / "stale" / second.name).exists()


def test_other_settings_start_afresh(tmp_path):
    hp = {"n_steps": 10, "batch_size": 20}
    train("ppo", "gfm_env/DroopTuning-v1", timesteps=40, seed=0, out_dir=tmp_path, hyperparams=hp, **TINY)
    train("ppo", "gfm_env/DroopTuning-v1", timesteps=40, seed=1, out_dir=tmp_path, hyperparams=hp, **TINY)
    assert read_sidecar(tmp_path / "final.zip")["stamp"]["seed"] == 1
    assert (tmp_path / "checkpoints" / "stale" / "ppo_20_steps.zip").exists()  # the seed-0 run's, set aside
    assert [e for e, _ in checkpoints(tmp_path / "checkpoints")] == [0, 20]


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


@pytest.mark.parametrize("algo, hp", [("ppo", {"n_steps": 10, "batch_size": 20}), ("sac", {"learning_starts": 10}),
                                      ("td3", {"learning_starts": 10})])
def test_a_resumed_run_is_the_uninterrupted_run_bit_for_bit(algo, hp, tmp_path, caplog):
    """The final model cut short, or one byte of it flipped, as a killed or damaged run leaves
    it: the rerun resumes from the last checkpoint with the lanes' and generators' states and
    ends with the very model of the run that was never interrupted (its weights' hash).
    On random events (the benchmark's training env), so the lanes' generators matter."""
    import logging

    from gfm_env.experiments.checkpoints import model_hash

    args = {**TINY, "checkpoint_every": 20}
    env_id = "gfm_env/DroopTuningRandom-v3"
    reference = train(algo, env_id, timesteps=60, seed=3, out_dir=tmp_path / "ref", hyperparams=hp, **args)
    expected = read_sidecar(reference)["model_hash"]
    assert expected == model_hash(ALGOS[algo].load(reference, device="cpu"))
    for damage in ("cut", "flip"):
        run = tmp_path / damage
        final = train(algo, env_id, timesteps=60, seed=3, out_dir=run, hyperparams=hp, **args)
        data = bytearray(final.read_bytes())
        if damage == "cut":
            final.write_bytes(bytes(data[:len(data) // 2]))
        else:
            data[len(data) // 2] ^= 0xFF
            final.write_bytes(bytes(data))
        with caplog.at_level(logging.INFO):
            train(algo, env_id, timesteps=60, seed=3, out_dir=run, hyperparams=hp, **args)
        assert "resuming" in caplog.text and status(final) == "ok"
        assert model_hash(ALGOS[algo].load(final, device="cpu")) == read_sidecar(final)["model_hash"] == expected
        logged = [_without_time(r) for r in _monitor_rows(run)]
        assert len(logged) == 6 and logged == [_without_time(r) for r in _monitor_rows(tmp_path / "ref")]
        caplog.clear()


def _without_time(row: str) -> str:
    """A monitor row without its wall-clock column (r, l, t, then the info keywords)."""
    r, length, _, *rest = row.split(",")
    return ",".join([r, length, *rest])


def test_a_checkpoint_without_a_resume_state_retrains_from_the_start_and_says_so(tmp_path, caplog):
    import logging

    from gfm_env.experiments.checkpoints import model_hash

    hp = {"n_steps": 10, "batch_size": 20}
    final = train("ppo", "gfm_env/DroopTuningRandom-v3", timesteps=40, seed=0, out_dir=tmp_path, hyperparams=hp,
                  **TINY)
    expected = read_sidecar(final)["model_hash"]
    for state in (tmp_path / "checkpoints").glob("ppo_state_*_steps.pkl"):  # as a run of the old code left them
        state.unlink()
    for _, path in checkpoints(tmp_path / "checkpoints"):
        record = read_sidecar(path)
        record.pop("resume_state")
        sidecar(path).write_text(json.dumps(record))
    final.write_bytes(final.read_bytes()[:100])
    with caplog.at_level(logging.WARNING):
        train("ppo", "gfm_env/DroopTuningRandom-v3", timesteps=40, seed=0, out_dir=tmp_path, hyperparams=hp, **TINY)
    assert "has no resume state" in caplog.text and "retraining from the start" in caplog.text
    assert read_sidecar(final)["model_hash"] == expected == model_hash(ALGOS["ppo"].load(final, device="cpu"))
