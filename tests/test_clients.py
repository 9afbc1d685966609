"""The ecosystem's clients, run unchanged: rl-baselines3-zoo and a plain (non-editable) wheel.

Both are slow (``pytest -m slow tests/test_clients.py``, about 3 minutes): the zoo trains
with its own DummyVecEnv of single envs, and a fresh venv compiles the numba kernel anew.
"""

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from gfm_env.experiments.sweep import QUICK_STEP, sweep_gains
from gfm_env.experiments.training import HYPERPARAMS

ROOT = Path(__file__).resolve().parents[1]
TINY = {"ppo": ["n_envs:2", "n_steps:16", "batch_size:32"], "a2c": ["n_envs:2", "n_steps:8"],
        "sac": ["n_envs:2", "learning_starts:8", "buffer_size:1000", "gradient_steps:1"],
        "td3": ["n_envs:2", "learning_starts:8", "buffer_size:1000", "gradient_steps:1"],
        "ddpg": ["n_envs:2", "learning_starts:8", "buffer_size:1000", "gradient_steps:1"]}


def _run(cmd: list[str], cwd: Path, timeout: int = 600) -> str:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    assert done.returncode == 0, f"{' '.join(cmd)} failed:\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"
    return done.stdout


@pytest.mark.slow
@pytest.mark.parametrize("algo", sorted(TINY))
def test_rl_zoo_trains_and_enjoys_on_the_shipped_yaml(algo, tmp_path):
    pytest.importorskip("rl_zoo3")
    env_id = "gfm_env/DroopTuning-v0"
    _run([sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", env_id, "--gym-packages", "gfm_env",
          "-conf", str(HYPERPARAMS / f"{algo}.yml"), "-n", "48", "--eval-freq", "-1", "--log-folder", "logs",
          "--seed", "0", "-params", *TINY[algo], "env_kwargs:dict(n_events=8)"], tmp_path)
    run_dir = tmp_path / "logs" / algo / "gfm_env-DroopTuning-v0_1"
    assert (run_dir / "gfm_env-DroopTuning-v0.zip").exists()
    out = _run([sys.executable, "-m", "rl_zoo3.enjoy", "--algo", algo, "--env", env_id, "--gym-packages", "gfm_env",
                "-f", "logs", "--exp-id", "1", "-n", "16", "--no-render", "--env-kwargs", "n_events:8"], tmp_path)
    assert "Episode Length 8" in out and "Mean reward" in out


@pytest.mark.slow
def test_a_plain_wheel_runs_every_subcommand(tmp_path):
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels),
          str(ROOT)], tmp_path)
    (wheel,) = wheels.glob("gfm_env-*.whl")
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], tmp_path)
    py = venv / "bin" / "python"
    # The fresh venv takes its dependencies from this one (a path line in a .pth file: the
    # editable install's own hooks there are not run), and gfm_env itself from the wheel.
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp_path).strip())
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], tmp_path)
    work = tmp_path / "work"
    work.mkdir()
    where = _run([str(py), "-c", "import gfm_env, agents; print(gfm_env.__file__); print(agents.__file__)"], work)
    assert all(line.startswith(str(venv)) for line in where.split()), where
    cli = str(venv / "bin" / "gfm-env")
    for sub in ("reproduce", "sweep", "calibrate", "train", "bench", "benchmark"):
        assert "usage: gfm-env" in _run([cli, sub, "--help"], work)
    _run([cli, "sweep", "--quick", "--out", "out"], work)
    assert len((work / "out" / "sweep.csv").read_text().splitlines()) == 1 + 4 * len(sweep_gains(QUICK_STEP))
    _run([cli, "train", "--algo", "ppo", "--env", "gfm_env/DroopTuning-v0", "--timesteps", "32", "--n-envs", "2",
          "--eval-freq", "16", "--out", "run"], work)  # reads the YAML shipped as package data
    assert (work / "run" / "final.zip").exists()


@pytest.mark.slow
def test_rllib_ppo_recipe_in_its_own_venv(tmp_path):
    """scripts/rllib_ppo.py as its docstring runs it: a venv with ray[rllib] (which pins an
    older Gymnasium) that sees this project's packages behind its own; two PPO iterations on
    the vector entry point."""
    venv = tmp_path / "venv-rllib"
    _run([sys.executable, "-m", "venv", str(venv)], tmp_path)
    py = venv / "bin" / "python"
    _run([str(py), "-m", "pip", "install", "-q", "ray[rllib]==2.61.0"], tmp_path, timeout=900)
    own = _run([str(py), "-c", "import site; print(site.getsitepackages()[0])"], tmp_path).strip()
    main = sysconfig.get_paths()["purelib"]
    Path(own, "zz_gfm_env.pth").write_text(f"import site; site.addsitedir({main!r})\n")
    out = tmp_path / "rllib.json"
    _run([str(py), str(ROOT / "scripts" / "rllib_ppo.py"), "--iterations", "2", "--num-envs", "4", "--n-events", "12",
          "--batch", "48", "--out", str(out)], tmp_path)
    import json

    history = json.loads(out.read_text())["history"]
    assert [h["events"] for h in history] == [48, 96]
    assert all(h["episode_return_mean"] is not None and -1e4 < h["episode_return_mean"] < 0 for h in history)
