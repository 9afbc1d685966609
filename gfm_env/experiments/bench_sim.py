"""Benchmark the simulator: single-event latency, batched throughput, accuracy.

Writes ``results/bench_sim.json`` and prints a table. Command line (``gfm-env bench`` or
``python scripts/bench_sim.py``; both keep BLAS on one thread, the kernel has its own)::

    gfm-env bench [--repeats 10] [--out results/bench_sim.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from gfm_env.paper import MP_RANGE


def _timed(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="gfm-env bench", description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10, help="timing repeats (median is reported)")
    parser.add_argument("--out", type=Path, default=Path("results/bench_sim.json"))
    args = parser.parse_args(argv)

    import numba

    from gfm_env.scenarios import default_disturbance
    from gfm_env.simulator import get_system, simulate

    system = get_system("S1")
    event = default_disturbance()
    t0 = time.perf_counter()
    simulate(system, event, 0.011)  # compile (or load the kernel cache)
    warmup_s = time.perf_counter() - t0

    single_s, traj = _timed(lambda: simulate(system, event, 0.011), args.repeats)
    fev = traj.stats.n_fev
    numpy_s, _ = _timed(lambda: simulate(system, event, 0.011, engine="numpy"), max(1, args.repeats // 5))

    batched = {}
    for B in (1, 16, 64, 256):
        mps = np.linspace(*MP_RANGE, B)
        dt, tr = _timed(lambda mps=mps: simulate(system, event, mps), 3 if B < 256 else 2)
        batched[str(B)] = B / dt

    import gymnasium as gym

    import gfm_env  # noqa: F401  (registers the environments)

    # Env overheads: a vector_entry_point step of 64 envs vs the batched simulation it runs,
    # and one env step vs one simulate call (same gains, same event).
    venv = gym.make_vec("gfm_env/DroopTuning-v0", num_envs=64, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    actions = np.linspace(-1, 1, 64, dtype=np.float32)[:, None]
    gains = MP_RANGE[0] + 0.5 * (actions[:, 0] + 1) * (MP_RANGE[1] - MP_RANGE[0])
    venv.step(actions)  # references cached
    vec_s, _ = _timed(lambda: venv.step(actions), 2)
    sim64_s, _ = _timed(lambda: simulate(system, event, gains), 2)
    env = gym.make("gfm_env/DroopTuning-v0")
    env.reset(seed=0)
    mid = np.zeros(1, dtype=np.float32)
    env_s, _ = _timed(lambda: env.step(mid), args.repeats)
    sim1_s, _ = _timed(lambda: simulate(system, event, 0.0125), args.repeats)

    ref = simulate(system, event, 0.011, rtol=1e-10, atol=1e-12)
    err = max(np.max(np.abs(traj.dw_sg - ref.dw_sg)), np.max(np.abs(traj.dw_gfm - ref.dw_gfm)))

    result = {
        "single_event_s": single_s,
        "batched_events_per_s": batched,
        "max_freq_error_pu": float(err),
        "derivative_calls_per_event": fev,
        "us_per_derivative_call": single_s / fev * 1e6,
        "numpy_engine_single_event_s": numpy_s,
        "vector_env_step_64_over_batched_sim": vec_s / sim64_s,
        "single_env_step_overhead": env_s / sim1_s - 1.0,
        "kernel_warmup_s": warmup_s,
        "event": event.name,
        "window_s": 10.0,
        "threads": numba.get_num_threads(),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(args.out)

    print(f"one 10-s S1 event (mp 0.011):  {single_s * 1e3:8.1f} ms   target <= 50 ms")
    print(f"  derivative calls / event:    {fev:8d}      {result['us_per_derivative_call']:.2f} us each")
    print(f"  numpy reference engine:      {numpy_s * 1e3:8.1f} ms")
    for B, rate in batched.items():
        print(f"batched B={B:>3}:                {rate:8.1f} events/s" + ("   target >= 500" if B == "256" else ""))
    print(f"vector env step (64) / batched simulate: {vec_s / sim64_s:6.3f}   target <= 1.2")
    print(f"single env step overhead over simulate:  {100 * (env_s / sim1_s - 1):+6.1f} %  target <= 5 %")
    print(f"max frequency error:           {err:8.1e} pu   target <= 1e-6 (vs rtol 1e-10)")
    print(f"wrote {args.out}")
