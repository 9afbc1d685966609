"""Every bad-input promise a docstring makes: a clear error naming the parameter.

The env arguments are in tests/test_config.py; the simulator's window, gain and engine
checks in tests/test_simulator.py. This file holds the rest, one case per promise.
"""

import re

import gymnasium as gym
import numpy as np
import pytest

import gfm_env  # noqa: F401
from agents import AdaptiveRelayESC, Oracle, PerturbationESC, RelayESC
from agents.base import Agent, unpack
from gfm_env.case68 import load_case68
from gfm_env.config import make_config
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
        (lambda: make_config(sampler={"trippable": ("26-99",)}), "sampler.trippable: branch 26-99 is not in"),
        (lambda: make_config(grid="kundur", sampler={"n_buses_range": (3, 5)}), "n_buses_range: grid kundur has 2"),
        (lambda: LineTrip("26"), "LineTrip branch must be written 'from-to'"),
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
        # a setting that cannot change the reward is refused, saying why
        (lambda: gym.make("gfm_env/DroopTuning-v3", cost={"v_inertia": 1e12}),
         "cost.v_inertia has no effect on the reward, so only 1.0 is taken"),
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


def test_a_line_trip_of_the_wrong_type_names_the_field():
    with pytest.raises(TypeError, match=r"LineTrip branch must be a str 'from-to'.*got 26 \(int\)"):
        LineTrip(26)
    with pytest.raises(TypeError, match="LineTrip t must be a real number"):
        LineTrip("26-28", t="0.5")


def test_v_inertia_cancels_in_the_normalised_cost():
    """Why it is refused: the same event at any v_inertia gives the same normalised J."""
    from gfm_env.evaluate import score
    from gfm_env.scenarios import default_disturbance

    system = get_system("S1")
    J = [float(score(system, default_disturbance(), 0.011, spec=CostSpec(v_inertia=v)).J[0]) for v in (1e-6, 1.0, 1e6)]
    assert J[0] == pytest.approx(J[1], rel=1e-12) and J[2] == pytest.approx(J[1], rel=1e-12)


@pytest.mark.parametrize("argv, match", [
    (["reproduce", "--quick", "--out", "/proc/gfm_env_x"], "--out: /proc/gfm_env_x cannot be written"),
    (["benchmark", "--quick", "--out", "/proc/gfm_env_x"], "--out: /proc/gfm_env_x cannot be written"),
    (["sweep", "--plot-only", "--out", "{tmp}/none"], r"--plot-only: .*none/sweep.csv does not exist"),
    (["sweep", "--plot-only", "--out", "{tmp}/garbage"], r"--plot-only: .*garbage/sweep.csv is truncated or corrupted"),
])
def test_jobs_name_the_path_they_cannot_read_or_write(argv, match, tmp_path):
    """A folder that cannot be written, or a result file that is missing or not the job's,
    gets one sentence naming it (exit 2), not a traceback."""
    import subprocess
    import sys

    (tmp_path / "garbage").mkdir()
    (tmp_path / "garbage" / "sweep.csv").write_text("garbage,,x\n")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    done = subprocess.run([sys.executable, "-m", "gfm_env.experiments.cli", *argv], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert re.search(match, done.stderr), done.stderr


def test_a_read_only_out_folder_is_named(tmp_path):
    """``--out`` on a read-only file system (EROFS: root cannot write there either): one
    sentence naming the folder, exit 2. Needs a read-only mount, which the test makes (and
    removes) where it may."""
    import os
    import subprocess
    import sys

    ro = tmp_path / "ro"
    ro.mkdir()
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(ro)], capture_output=True)
    if made.returncode != 0:
        pytest.skip(f"cannot make a read-only mount here ({made.stderr.decode().strip()})")
    try:
        assert not os.access(ro, os.W_OK) or subprocess.run(["touch", str(ro / "x")]).returncode != 0
        for job in (["benchmark", "--quick"], ["sweep", "--quick"], ["train", "--timesteps", "8"]):
            done = subprocess.run([sys.executable, "-m", "gfm_env.experiments.cli", *job, "--out", str(ro / "b")],
                                  capture_output=True, text=True, timeout=300)
            assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
            assert f"--out: {ro / 'b'} cannot be written" in done.stderr and "Read-only file system" in done.stderr
    finally:
        subprocess.run(["umount", str(ro)], capture_output=True)


def test_the_lock_of_a_folder_that_cannot_be_written_is_a_parser_error(tmp_path, monkeypatch, capsys):
    """Where the folder checks pass but taking the lock fails (a mount gone read-only since):
    the job's parser names the folder."""
    import argparse
    import errno

    from gfm_env.experiments import flags

    def refuse(folder):
        raise OSError(errno.EROFS, "Read-only file system", str(folder / ".gfm_env.lock"))

    monkeypatch.setattr(flags, "folder_lock", refuse)
    parser = argparse.ArgumentParser(prog="gfm-env job")
    with pytest.raises(SystemExit) as exit_, flags.locked(parser, tmp_path):
        pass
    assert exit_.value.code == 2
    assert f"--out: {tmp_path} cannot be written (Read-only file system: {tmp_path / '.gfm_env.lock'})" in \
        capsys.readouterr().err


def test_an_existing_result_file_may_be_written_again_and_a_file_under_a_file_may_not(tmp_path, capsys):
    """``--out FILE`` (``gfm-env bench``): a second run replaces the first one's file; a path
    under a file, or a folder where a file is wanted, is refused naming the flag."""
    import argparse

    from gfm_env.experiments.flags import check_out

    parser = argparse.ArgumentParser(prog="gfm-env bench")
    (tmp_path / "bench.json").write_text("{}\n")
    check_out(parser, tmp_path / "bench.json", folder=False)  # no exit: written again
    check_out(parser, tmp_path / "new" / "bench.json", folder=False)  # a folder still to make
    for path, match in ((tmp_path / "bench.json" / "x.json", "is a file, so"), (tmp_path, "must be a file")):
        with pytest.raises(SystemExit):
            check_out(parser, path, folder=False)
        err = capsys.readouterr().err
        assert match in err and "--out" in err, err
