"""SB3 baselines and the benchmark: smoke runs with tiny budgets."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gfm_env.experiments.training import ALGOS, load_hyperparams, train
from gfm_env.observation import ObservationLayout

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_tiny_training_run_and_resume(algo, tmp_path):
    final = train(algo, "gfm_env/DroopTuning-v0", timesteps=40, seed=0, out_dir=tmp_path, n_envs=2, eval_freq=20,
                  progress=False, n_events=10)
    assert final.exists() and (tmp_path / "monitor.csv").exists()
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("*.zip"))
    # Asking for more events resumes from the newest checkpoint.
    train(algo, "gfm_env/DroopTuning-v0", timesteps=60, seed=0, out_dir=tmp_path, n_envs=2, eval_freq=20,
          progress=False, n_events=10)
    model = ALGOS[algo].load(final, device="cpu")
    assert model.num_timesteps >= 60
    action, _ = model.predict(np.zeros((1, ObservationLayout().size), dtype=np.float32), deterministic=True)
    assert action.shape == (1, 1)


def test_hyperparameters_keyed_by_env_id():
    assert load_hyperparams("td3", "gfm_env/DroopTuningRandom-v0")["noise_type"] == "normal"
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


def test_benchmark_script_smoke(tmp_path):
    subprocess.run([sys.executable, "scripts/benchmark.py", "--seeds", "2", "--events", "4", "--scenarios", "case1",
                    "--out", str(tmp_path)], cwd=ROOT, check=True, capture_output=True)
    for name in ("benchmark.csv", "benchmark_traces.csv", "benchmark.md", "benchmark_droop_cost.png"):
        assert (tmp_path / name).exists()
    header = (tmp_path / "benchmark.csv").read_text().splitlines()[0].split(",")
    for col in ("agent", "scenario", "seed", "cumulative_regret", "mean_cost", "events_to_2pct", "tracking_lag",
                "droop_oscillation", "unstable_events"):
        assert col in header
    # Figures come from the result files alone.
    subprocess.run([sys.executable, "scripts/benchmark.py", "--plot-only", "--out", str(tmp_path)], cwd=ROOT,
                   check=True, capture_output=True)
