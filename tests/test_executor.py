"""Executors: same results in this process, in local processes and on Ray; bad flags named;
a killed Ray worker's task retried; a Ray job resumed by a local one through the stamps.

The Ray tests start a local Ray of 2 CPUs themselves (one per module, shut down at the
end); the fast ones run in the default suite, the rest are marked slow.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from gfm_env.executor import LocalExecutor, check_address, make_executor

GFM_ENV = [sys.executable, "-m", "gfm_env.experiments.cli"]


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run([*GFM_ENV, *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=600)


def test_import_gfm_env_does_not_import_ray():
    code = ("import sys, gfm_env, gfm_env.env, gfm_env.experiments.oracle, gfm_env.executor, "
            "gfm_env.experiments.benchmark, gfm_env.experiments.sweep, gfm_env.experiments.cli; "
            "assert 'ray' not in sys.modules, 'ray imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)


def test_local_executor_keeps_task_order_across_processes():
    with LocalExecutor(jobs=2) as ex:
        assert ex.map(abs, [-3, 2, -1, 0, -7]) == [3, 2, 1, 0, 7]
        assert ex.map(abs, [-4]) == [4]  # the pool is kept between calls
    assert LocalExecutor(1).map(abs, [-1, -2]) == [1, 2]


@pytest.mark.parametrize("kwargs, match", [
    ({"name": "dask"}, r"executor must be one of \['local', 'ray'\], got 'dask'"),
    ({"name": "local", "address": "127.0.0.1:6379"}, "ray_address needs executor='ray'"),
    ({"name": "local", "jobs": 0}, "jobs must be a positive integer"),
    ({"name": "ray", "address": "no-port"}, "ray_address must be 'host:port'"),
])
def test_make_executor_rejects_bad_arguments(kwargs, match):
    name = kwargs.pop("name")
    with pytest.raises(ValueError, match=match):
        make_executor(name, **kwargs)


def test_unreachable_address_is_named_quickly():
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"ray_address '127.0.0.1:1' is unreachable"):
        check_address("127.0.0.1:1")
    assert time.perf_counter() - t0 < 10


@pytest.mark.parametrize("args, flag", [
    (["--executor", "spark"], "--executor must be one of local, ray, got 'spark'"),
    (["--executor", "ray", "--ray-address", "127.0.0.1:1"], "--ray-address: ray_address '127.0.0.1:1' is unreachable"),
    (["--ray-address", "127.0.0.1:6379"], "--ray-address needs --executor ray"),
    (["--jobs", "0"], "--jobs must be a positive integer, got 0"),
])
def test_cli_names_the_bad_flag(tmp_path, args, flag):
    res = _cli("sweep", "--quick", "--out", str(tmp_path), *args)
    assert res.returncode == 2, res.stderr
    assert flag in res.stderr
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "sweep.csv").exists()


# -- on a local Ray ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ray_executor():
    pytest.importorskip("ray")
    from gfm_env.executor import RayExecutor

    ex = RayExecutor(num_cpus=2)
    yield ex
    ex.close()
    import ray

    assert not ray.is_initialized()


def test_sweep_on_ray_equals_local(tmp_path):
    """``gfm-env sweep --quick`` writes the same sweep.csv, byte for byte, on either executor."""
    local, remote = tmp_path / "local", tmp_path / "ray"
    res = _cli("sweep", "--quick", "--out", str(local))
    assert res.returncode == 0, res.stderr
    res = _cli("sweep", "--quick", "--executor", "ray", "--out", str(remote))
    assert res.returncode == 0, res.stderr
    assert (local / "sweep.csv").read_bytes() == (remote / "sweep.csv").read_bytes()


def _worker_pids(marker: str) -> list[int]:
    """PIDs of Ray workers whose process title names ``marker`` (Ray titles a busy worker
    ``ray::<remote function>``; every task of :class:`RayExecutor` runs ``_ray_call``)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        if cmdline.startswith("ray::") and marker in cmdline:
            pids.append(int(entry.name))
    return pids


def _oracle_chunks():
    from gfm_env.experiments.benchmark import QUICK, evaluation_lists, scenario_config

    budget = dataclasses.replace(QUICK, scenarios=("random",))
    cfg = scenario_config("random", budget.n_events)
    events = evaluation_lists(budget)["random"][1000]
    gains = np.linspace(0.004, 0.02, 24)
    tasks = []
    for topology in sorted({e.topology for e in events}):
        evs = [e for e in events if e.topology == topology]
        pairs = [(e, g) for e in evs for g in gains]
        for start in range(0, len(pairs), 64):
            chunk = pairs[start:start + 64]
            tasks.append((cfg, topology, [e.disturbance for e, _ in chunk], np.array([g for _, g in chunk]),
                          [e.refs for e, _ in chunk]))
    return tasks


@pytest.mark.slow
def test_killed_worker_task_is_retried_with_the_same_result(ray_executor):
    """SIGKILL a Ray worker while it simulates an oracle chunk: Ray retries the task on a
    new worker, and the job's J equal those of the same chunks run here."""
    from gfm_env.experiments.oracle import charged_chunk

    tasks = _oracle_chunks()
    assert len(tasks) >= 4
    expected = [charged_chunk(t) for t in tasks]
    out: dict[str, object] = {}

    def job():
        try:
            out["J"] = ray_executor.map(charged_chunk, tasks)
        except BaseException as err:  # noqa: BLE001 - reported below
            out["error"] = err

    thread = threading.Thread(target=job)
    thread.start()
    killed = None
    deadline = time.time() + 300
    while killed is None and time.time() < deadline and thread.is_alive():
        pids = _worker_pids("_ray_call")
        if pids:
            killed = pids[0]
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.05)
    thread.join(600)
    assert killed is not None, "no worker was seen running a chunk"
    assert "error" not in out, out.get("error")
    for got, want in zip(out["J"], expected):
        np.testing.assert_array_equal(got, want)


@pytest.mark.slow
def test_ray_job_resumes_locally_through_the_stamps(tmp_path, ray_executor):
    """A benchmark run on Ray, interrupted after a training run's checkpoint, finishes on
    the local executor: the oracle is not redone, the interrupted run resumes from its
    intact checkpoint (kept, not rewritten), and evaluating the same policies on Ray again
    gives the local traces byte for byte."""
    from gfm_env.experiments.benchmark import QUICK, Benchmark
    from gfm_env.provenance import read_sidecar

    budget = dataclasses.replace(QUICK, algos=("a2c",), tuners=("relay_esc",), train_seeds=1,
                                 scenarios=("case1", "random"))
    bench = Benchmark(tmp_path, budget, executor=ray_executor)
    steps = {s.name: s for s in bench.steps()}
    bench.out.mkdir(parents=True, exist_ok=True)
    for name in ("lists", "constants", "oracle", "search", "training"):  # as the runner does, then "killed"
        stamp = bench.stamp(steps[name])
        steps[name].run()
        for f in steps[name].outputs:
            from gfm_env.provenance import seal

            seal(tmp_path / f, stamp)
    oracle_mtime = (tmp_path / "oracle.csv").stat().st_mtime_ns
    run_dir = tmp_path / "rl" / "a2c_s0"
    ckpts = sorted((run_dir / "checkpoints").glob("*_steps.zip"), key=lambda p: read_sidecar(p)["events"])
    assert len(ckpts) >= 2
    # The interruption: the final model and the newest checkpoint never got written.
    for path in (run_dir / "final.zip", ckpts[-1]):
        path.unlink()
    kept = {p.name: p.stat().st_mtime_ns for p in ckpts[:-1]}
    with LocalExecutor(1) as local:
        Benchmark(tmp_path, budget, executor=local).run()
    assert (tmp_path / "oracle.csv").stat().st_mtime_ns == oracle_mtime
    assert (run_dir / "final.zip").exists() and ckpts[-1].exists()
    assert {name: (run_dir / "checkpoints" / name).stat().st_mtime_ns for name in kept} == kept  # resumed, not redone
    local_traces = (tmp_path / "traces.csv").read_bytes()
    (tmp_path / "traces.csv").unlink()
    Benchmark(tmp_path, budget, executor=ray_executor).evaluate()
    assert (tmp_path / "traces.csv").read_bytes() == local_traces


# -- gfm-env tune ---------------------------------------------------------------------------
def test_tune_rejects_zero_trials_without_starting_ray(tmp_path):
    res = _cli("tune", "--algo", "ppo", "--trials", "0", "--out", str(tmp_path))
    assert res.returncode == 2 and "--trials must be a positive integer, got 0" in res.stderr
    assert "Traceback" not in res.stderr and not any(tmp_path.iterdir())


def test_tune_names_an_unreachable_address(tmp_path):
    res = _cli("tune", "--trials", "2", "--ray-address", "127.0.0.1:1", "--out", str(tmp_path))
    assert res.returncode == 2 and "--ray-address: ray_address '127.0.0.1:1' is unreachable" in res.stderr


@pytest.mark.slow
def test_tiny_tune_writes_a_zoo_yaml_the_zoo_trains_from(tmp_path):
    """Three ASHA trials of PPO on a local Ray; the best configuration comes back in the zoo
    layout, within the search space, and rl_zoo3.train runs from the file unchanged."""
    import ray
    import yaml

    from gfm_env.experiments.training import load_hyperparams
    from gfm_env.experiments.tune import SPACES, run_tune
    from gfm_env.provenance import status

    env_id = "gfm_env/DroopTuningRandom-v1"
    fixed = {"n_envs": 2, "n_steps": 8, "batch_size": 16}
    running = ray.is_initialized()  # the module's Ray, if an earlier test started it
    path = run_tune("ppo", 3, tmp_path, env_id, train_events=32, rungs=2, val_lists=2, val_events=4, num_cpus=2,
                    fixed=fixed)
    assert ray.is_initialized() == running  # a Ray the search started is stopped again
    entry = yaml.safe_load(path.read_text())[env_id]
    base = load_hyperparams("ppo", env_id)
    assert set(entry) == set(base) and {k: entry[k] for k in fixed} == fixed
    for key, (kind, *args) in SPACES["ppo"].items():
        if key in fixed:
            continue
        if kind == "choice":
            assert entry[key] in args[0]
        else:
            assert args[0] <= entry[key] <= args[1]
    from gfm_env.results import read_csv

    rows = read_csv(tmp_path / "tune_ppo.csv")
    assert len(rows) == 3 and max(int(r["rungs"]) for r in rows) == 2
    finished = [r for r in rows if int(r["rungs"]) == 2]
    assert float(min(finished, key=lambda r: float(r["mean_cost"]))["config/learning_rate"]) == entry["learning_rate"]
    assert status(path, None) == "ok" and status(tmp_path / "tune_ppo.csv", None) == "ok"
    mtime = path.stat().st_mtime_ns
    again = run_tune("ppo", 3, tmp_path, env_id, train_events=32, rungs=2, val_lists=2, val_events=4, num_cpus=2,
                     fixed=fixed)
    assert again == path and path.stat().st_mtime_ns == mtime  # stamped: not redone
    res = subprocess.run([sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", env_id, "--gym-packages",
                          "gfm_env", "-conf", str(path), "-n", "16", "--eval-freq", "-1", "--log-folder", "logs",
                          "--seed", "0", "-params", "env_kwargs:dict(n_events=8)"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=600,
                         env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    assert res.returncode == 0, res.stderr[-3000:]
    assert list((tmp_path / "logs" / "ppo").glob("*/*.zip"))


def test_scale_projection_model():
    """T(W) = ceil(n/W) t + n o: rounds of tasks plus the driver's per-task cost; no gain past n workers."""
    from gfm_env.experiments.bench_scale import job_time, projection

    assert job_time(4, 1.0, 0.01, 2) == pytest.approx(2.04)
    job = projection({"j": {"tasks": 4, "task_s": 1.0}}, overhead=0.01, cores=2, machines=(1, 2, 4))["j"]
    assert [r["workers"] for r in job["rows"]] == [2, 4, 8]
    assert [r["speedup"] for r in job["rows"]] == pytest.approx([4.04 / 2.04, 4.04 / 1.04, 4.04 / 1.04])
    assert job["workers_where_overhead_is_half"] is None
    tiny = projection({"j": {"tasks": 1000, "task_s": 0.001}}, overhead=0.001, cores=2, machines=(1,))["j"]
    assert tiny["workers_where_overhead_is_half"] == 2  # driver cost 1 s vs 0.5 s of compute
