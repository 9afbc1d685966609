"""Scale figures of the executors: sweep throughput, Ray's per-task overhead, a projection.

Writes ``results/bench_scale.json`` (numbers, conditions, version) and prints a table.
Command line (``gfm-env scale`` or ``python scripts/bench_scale.py``)::

    gfm-env scale [--step 0.0005] [--repeats 3] [--overhead-tasks 200] [--out results/bench_scale.json]

Measured on this machine:

- events/s of the Fig. 3 sweep job (one task per topology, each a batched simulation of
  every gain) with the local executor in this process, with local processes, and with
  Ray at 1 and 2 workers; the first call (workers starting, the compiled kernel loading
  from its cache) is reported apart from the warm median;
- Ray's per-task overhead: the wall time per task of ``overhead_tasks`` tasks that do
  nothing, bare and carrying an oracle chunk's payload (its pickled size is reported);
  that is the driver's submit/collect cost, the part that does not shrink with workers.

Projected (a model on the measured constants, not a measurement on many machines): a job
of ``n`` tasks of ``t`` seconds each on ``W`` workers, with the driver spending ``o``
seconds per task, takes ``T(W) = ceil(n/W) * t + n * o``. The projection prints the
speedup and efficiency ``T(1) / (W T(W))`` for the project's real jobs at 1-64 machines of
this size, and the worker count past which the overhead or the number of tasks (idle
workers) bounds the job.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import platform
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from gfm_env.executor import LocalExecutor, RayExecutor
from gfm_env.experiments.flags import check_out, require_positive


def _noop(task: Any) -> int:
    return 0 if task is None else len(pickle.dumps(task))


def sweep_throughput(executor: Any, gains: np.ndarray, repeats: int) -> dict[str, float]:
    """First-call and warm-median events/s of the sweep job on ``executor``."""
    from gfm_env.experiments.sweep import sweep_rows

    events = 4 * len(gains)
    times = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        rows = sweep_rows(gains, executor=executor)
        times.append(time.perf_counter() - t0)
        assert len(rows) == events
    warm = statistics.median(times[1:])
    return {"events": events, "first_s": times[0], "warm_s": warm, "events_per_s": events / warm}


def task_overhead(executor: RayExecutor, n: int, payload: Any = None) -> float:
    """Wall time per task of ``n`` tasks that do (almost) nothing [s]."""
    executor.map(_noop, [payload] * min(n, 8))  # warm the workers
    t0 = time.perf_counter()
    executor.map(_noop, [payload] * n)
    return (time.perf_counter() - t0) / n


def oracle_payload() -> Any:
    """An oracle chunk task of the benchmark's full random lists (256 rows)."""
    import dataclasses

    from gfm_env.experiments.benchmark import FULL, evaluation_lists, scenario_config

    budget = dataclasses.replace(FULL, scenarios=("random",), random_lists=5)
    cfg = scenario_config("random", budget.n_events)
    events = [e for plan in evaluation_lists(budget)["random"].values() for e in plan if e.topology == "S1"]
    events = (events * (256 // len(events) + 1))[:256]
    return (cfg, "S1", [e.disturbance for e in events], np.full(len(events), 0.0125), [e.refs for e in events])


def job_time(tasks: int, task_s: float, overhead: float, workers: int) -> float:
    """``T(W) = ceil(n/W) t + n o`` [s]: rounds of tasks on the workers plus the driver's cost per task."""
    return math.ceil(tasks / workers) * task_s + tasks * overhead


def projection(jobs: dict[str, dict[str, float]], overhead: float, cores: int,
               machines: tuple[int, ...] = (1, 2, 4, 8, 16, 32, 64)) -> dict[str, Any]:
    """Speedup and efficiency of each job on ``machines`` x ``cores`` workers (model above)."""
    out: dict[str, Any] = {}
    for name, job in jobs.items():
        n, t = int(job["tasks"]), float(job["task_s"])
        t1 = job_time(n, t, overhead, 1)
        rows = []
        for m in machines:
            w = m * cores
            tw = job_time(n, t, overhead, w)
            rows.append({"machines": m, "workers": w, "time_s": tw, "speedup": t1 / tw, "efficiency": t1 / (w * tw)})
        # Where it stops scaling: more workers than tasks, or the driver's share above half.
        bound_tasks = n
        bound_overhead = next((r["workers"] for r in rows if n * overhead > 0.5 * r["time_s"]), None)
        out[name] = {**job, "rows": rows, "workers_beyond_which_idle": bound_tasks,
                     "workers_where_overhead_is_half": bound_overhead}
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="gfm-env scale", description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=0.0005, help="sweep gain step [pu] (0.0005: 160 events)")
    parser.add_argument("--repeats", type=int, default=3, help="warm repeats per executor")
    parser.add_argument("--overhead-tasks", type=int, default=200, help="no-op tasks for the overhead")
    parser.add_argument("--out", type=Path, default=Path("results/bench_scale.json"))
    args = parser.parse_args(argv)
    require_positive(parser, args, "repeats", "overhead_tasks")
    check_out(parser, args.out, folder=False)
    from gfm_env.experiments.sweep import sweep_gains

    try:
        gains = sweep_gains(args.step)
    except ValueError as err:
        parser.error(f"--step: {err}")
    import gfm_env

    cores = os.cpu_count() or 1
    result: dict[str, Any] = {"version": gfm_env.__version__, "python": platform.python_version(),
                              "machine": platform.machine(), "cpus": cores,
                              "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"), "sweep_step": args.step}
    sweep: dict[str, Any] = {"in-process (local, jobs 1)": sweep_throughput(None, gains, args.repeats)}
    with LocalExecutor(cores) as local:
        sweep[f"local, jobs {cores}"] = sweep_throughput(local, gains, args.repeats)
    for workers in (1, 2):
        with RayExecutor(num_cpus=workers) as ray_exec:
            sweep[f"ray, {workers} worker{'s' if workers > 1 else ''}"] = sweep_throughput(ray_exec, gains,
                                                                                          args.repeats)
            if workers == cores or workers == 2:
                payload = oracle_payload()
                result["ray_overhead"] = {
                    "tasks": args.overhead_tasks, "workers": workers,
                    "noop_s_per_task": task_overhead(ray_exec, args.overhead_tasks),
                    "oracle_payload_bytes": len(pickle.dumps(payload)),
                    "payload_s_per_task": task_overhead(ray_exec, args.overhead_tasks, payload),
                }
    result["sweep"] = sweep
    one = sweep["ray, 1 worker"]
    per_event = one["warm_s"] / one["events"]  # one worker's seconds per event (batched)
    o = result["ray_overhead"]["payload_s_per_task"]
    # The project's jobs as task lists: tasks and seconds per task on one worker of this machine.
    jobs = {
        "sweep (4 topologies x 40 gains)": {"tasks": 4, "task_s": 40 * per_event},
        "oracle grid, full benchmark (~1,000 events x 21 gains, chunks of 256)": {"tasks": 84,
                                                                                   "task_s": 256 * per_event},
        "oracle golden round (~1,000 events, 4 topologies, chunks of 256)": {"tasks": 6, "task_s": 170 * per_event},
        "oracle golden round, chunks of 32 (CostTable(batch=32))": {"tasks": 32, "task_s": 32 * per_event},
        "oracle grid, one event per task (what batching avoids)": {"tasks": 21_000, "task_s": per_event},
        "training, full benchmark (4 algos x 5 seeds x 15,000 events)": {"tasks": 20, "task_s": 15_000 / 50.0},
    }
    result["per_event_s_one_worker"] = per_event
    result["projection"] = projection(jobs, o, cores)
    result["projection_note"] = ("model T(W) = ceil(n/W) t + n o on the measured o and t; training's t assumes "
                                 "50 events/s per single-thread worker (the full benchmark's measured rate)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(f"sweep job, {sweep['ray, 1 worker']['events']} events:")
    for name, r in sweep.items():
        print(f"  {name:28} {r['events_per_s']:7.1f} events/s warm  (first call {r['first_s']:.1f} s)")
    ov = result["ray_overhead"]
    print(f"ray per-task overhead: {1e3 * ov['noop_s_per_task']:.2f} ms bare, {1e3 * ov['payload_s_per_task']:.2f} ms "
          f"with an oracle chunk's {ov['oracle_payload_bytes'] / 1e3:.0f} kB")
    for name, job in result["projection"].items():
        cells = "  ".join(f"{r['machines']}:{r['speedup']:.1f}x/{r['efficiency']:.0%}" for r in job["rows"])
        half = job["workers_where_overhead_is_half"]
        print(f"  {name}: {job['tasks']} tasks of {job['task_s']:.2f} s; idle beyond {job['tasks']} workers; "
              f"driver overhead half the time from {half or 'beyond 64 machines'}"
              f"{' workers' if half else ''}\n    machines: speedup/efficiency  {cells}")
    print(f"(projection: {result['projection_note']})\n-> {args.out}")

