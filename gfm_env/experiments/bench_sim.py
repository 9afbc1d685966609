"""Benchmark the simulator: latency, batched throughput, accuracy, memory, compile cost.

Writes ``results/bench_sim.json`` (with the numbers, the conditions and the package
version) and prints a table. Command line (``gfm-env bench`` or ``python scripts/bench_sim.py``;
both keep BLAS on one thread, the solver has its own threads)::

    gfm-env bench [--repeats 10] [--memory-steps 10000] [--out results/bench_sim.json]
    gfm-env bench --grid kundur ieee39 ieee68 ieee68_tf [--out results/bench_grids.json]   # per grid

Measured:

- one 10-s S1 paper pulse at mp 0.011, its derivative calls and the time per call, and its
  calls at rtol 1e-3, 1e-5 and 1e-7 (nearly the same: stability, not accuracy, sets the step);
- batched throughput on the S1 pulse, gains over the paper's range (B = 1, 16, 64, 256), and
  on B random-mode events (mixed topologies, buses, trips; one call per topology);
- frequency error at default tolerances against SciPy's DOP853 at rtol 1e-10
  (:mod:`gfm_env.reference`) on the four reference events, Pmax/Imax event included;
- env overheads (64-env vector step over its batched simulation, one env step over one
  ``simulate``);
- RSS growth over ``--memory-steps`` random-mode env steps after a 500-step warm-up;
- the first call's compile in a fresh process with an empty numba cache, and the same
  call in a second process that loads the cache.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gfm_env.paper import MP_RANGE


def _times(fn, repeats: int) -> tuple[list[float], object]:
    """Wall time of each of ``repeats`` calls of ``fn`` [s], and its last result."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return times, out


def _timed(fn, repeats: int) -> tuple[float, object]:
    times, out = _times(fn, repeats)
    return statistics.median(times), out


def best_time(fn, repeats: int) -> float:
    """The fastest of ``repeats`` calls [s]: this VM's speed drifts by tens of percent over
    seconds, so a median can sit in a slow spell; the best shows what the code costs."""
    return min(_times(fn, repeats)[0])


def rss_bytes() -> int:
    """Resident set size of this process [bytes] (Linux /proc)."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def memory_growth(steps: int, warmup: int = 500, num_envs: int = 16) -> dict[str, float]:
    """RSS before and after ``steps`` random-mode env steps (events), after ``warmup`` steps.

    Steps a ``DroopTuningRandom`` vector env (the newest version) of ``num_envs`` with
    constant actions.
    """
    import gymnasium as gym

    import gfm_env

    venv = gym.make_vec(f"gfm_env/DroopTuningRandom-v{gfm_env.LATEST}", num_envs=num_envs,
                        vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    actions = np.zeros((num_envs, 1), dtype=np.float32)
    for _ in range(max(1, warmup // num_envs)):
        venv.step(actions)
    before = rss_bytes()
    t0 = time.perf_counter()
    for _ in range(max(1, steps // num_envs)):
        venv.step(actions)
    after = rss_bytes()
    return {"steps": steps, "warmup": warmup, "rss_before_mb": before / 2**20, "rss_after_mb": after / 2**20,
            "growth": after / before - 1.0, "seconds": time.perf_counter() - t0}


def compile_cost() -> dict[str, float]:
    """Seconds of the first ``simulate`` in a fresh process: with an empty numba cache
    (compiling), then again in a second process (loading the cache)."""
    code = ("import time; t0 = time.perf_counter()\n"
            "from gfm_env.simulator import get_system, simulate\n"
            "simulate(get_system('S1'), None, 0.011); print(time.perf_counter() - t0)\n")
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        runs = [float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                     check=True).stdout.split()[-1]) for _ in range(2)]
    return {"cold_s": runs[0], "cached_s": runs[1]}


def accuracy() -> dict[str, float]:
    """Max SG/GFM frequency error [pu] at default tolerances vs DOP853 at rtol 1e-10, per reference event."""
    from gfm_env.reference import reference_events, reference_simulation
    from gfm_env.simulator import get_system, simulate

    system, out = get_system("S1"), {}
    for key, event in reference_events().items():
        ref = reference_simulation(system, event, 0.011)
        tr = simulate(system, event, 0.011)
        out[key] = float(max(np.max(np.abs(tr.dw_sg[0] - ref["dw_sg"])), np.max(np.abs(tr.dw_gfm[0] - ref["dw_gfm"]))))
    return out


def random_batch_rate(B: int, seed: int = 0) -> tuple[float, int]:
    """Events/s on B random-mode events (mixed topologies), one ``simulate`` per topology;
    and how many of them are unstable. A second call with the same seed finds the events'
    reduced networks cached (the difference is their Kron reductions)."""
    from gfm_env.observation import TOPOLOGY_NAMES
    from gfm_env.scenarios import DisturbanceSampler
    from gfm_env.simulator import get_system, simulate

    rng = np.random.default_rng(seed)
    sampler = DisturbanceSampler()
    topologies = [TOPOLOGY_NAMES[i] for i in rng.integers(len(TOPOLOGY_NAMES), size=B)]
    events = [sampler.sample(rng, t) for t in topologies]
    gains = rng.uniform(*MP_RANGE, size=B)
    for t in TOPOLOGY_NAMES:  # build the systems and reduced matrices outside the timing
        get_system(t)
    t0 = time.perf_counter()
    unstable = 0
    for topology in TOPOLOGY_NAMES:
        rows = [i for i, t in enumerate(topologies) if t == topology]
        if rows:
            tr = simulate(get_system(topology), [events[i] for i in rows], gains[rows])
            unstable += int((~tr.stable).sum())
    return B / (time.perf_counter() - t0), unstable


def grid_speed(grid: object, repeats: int = 10, seed: int = 0, machines: str = "classical") -> dict[str, object]:
    """One grid's engine figures, on the numba threads the process has: the time to build its
    S1 system (power flow, initialisation, Kron reduction), one 10-s paper pulse at mp 0.011
    (median and best [ms], derivative calls), 64 of them batched over the gain range and 64
    random-mode events (its sampler, topologies and trips) [events/s]; with ``machines``
    (``ModelConfig.machines``)."""
    from gfm_env.config import make_config
    from gfm_env.env import event_plan
    from gfm_env.experiments.rollouts import env_kwargs
    from gfm_env.grid import as_grid
    from gfm_env.parameters import ModelConfig
    from gfm_env.scenarios import default_disturbance
    from gfm_env.simulator import System, get_system, simulate

    g = as_grid(grid)
    config = None if machines == "classical" else ModelConfig(machines=machines)
    t0 = time.perf_counter()
    system = System("S1", config, g)
    system.network_at(default_disturbance(), 0.1)
    build_s = time.perf_counter() - t0
    event = default_disturbance()
    simulate(system, event, 0.011)  # compile, or load the cache
    single_s, traj = _timed(lambda: simulate(system, event, 0.011), repeats)
    best_s = best_time(lambda: simulate(system, event, 0.011), 2 * repeats)
    mps = np.linspace(*MP_RANGE, 64)
    batch_s, _ = _timed(lambda: simulate(system, event, mps), 2)
    cfg = make_config(**{**env_kwargs("gfm_env/DroopTuningRandom-v3"), "grid": g, "n_events": 64})
    plan = event_plan(cfg, seed)
    gains = np.random.default_rng(seed).uniform(*MP_RANGE, size=len(plan))
    for t in {e.topology for e in plan}:
        get_system(t, config, grid=g)

    def random_batch() -> None:
        for t in dict.fromkeys(e.topology for e in plan):
            rows = [i for i, e in enumerate(plan) if e.topology == t]
            simulate(get_system(t, config, grid=g), [plan[i].disturbance for i in rows], gains[rows])

    random_s, _ = _timed(random_batch, 2)
    return {"grid": g.name, "model": machines, "buses": g.case.n_bus, "machines": g.case.n_gen, "gfms": g.n_gfm,
            "states": system.n_states, "build_s1_s": build_s, "single_event_ms": single_s * 1e3,
            "single_event_best_ms": best_s * 1e3, "derivative_calls": int(traj.stats.n_fev),
            "us_per_derivative_call": single_s / traj.stats.n_fev * 1e6,
            "batched_64_events_per_s": 64 / batch_s, "random_64_events_per_s": len(plan) / random_s}


def main_grids(names: list[str], repeats: int, out: Path, machines: tuple[str, ...] = ("classical",)) -> None:
    """``gfm-env bench --grid ... [--machines ...]``: :func:`grid_speed` of each grid with each
    machine model, printed and saved."""
    import numba

    import gfm_env

    rows = [grid_speed(name, repeats, machines=kind) for name in names for kind in machines]
    result = {"grids": rows, "conditions": {"threads": numba.get_num_threads(),
                                            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
                                            "machine": f"{platform.processor() or platform.machine()}, "
                                                       f"{os.cpu_count()} cores", "gfm_env": gfm_env.__version__}}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(out)
    print(f"{'grid':10} {'machines':9} {'buses':>5} {'SGs':>4} {'GFMs':>4} {'build S1':>9} {'one event':>10} "
          f"{'best':>7} {'calls':>6} {'batched 64':>11} {'random 64':>10}")
    for r in rows:
        print(f"{r['grid']:10} {r['model']:9} {r['buses']:5d} {r['machines']:4d} {r['gfms']:4d} "
              f"{r['build_s1_s'] * 1e3:7.1f} ms "
              f"{r['single_event_ms']:7.1f} ms {r['single_event_best_ms']:5.1f} ms {r['derivative_calls']:6d} "
              f"{r['batched_64_events_per_s']:7.0f} ev/s {r['random_64_events_per_s']:6.0f} ev/s")
    print(f"wrote {out} ({numba.get_num_threads()} numba threads)")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="gfm-env bench", description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10, help="timing repeats (median is reported)")
    parser.add_argument("--memory-steps", type=int, default=10_000, help="random-mode env steps for the RSS "
                        "figure (0 skips it)")
    parser.add_argument("--out", type=Path, default=None, help="results/bench_sim.json (results/bench_grids.json "
                        "with --grid)")
    parser.add_argument("--grid", nargs="+", metavar="GRID", help="per-grid engine figures of these grids only")
    parser.add_argument("--machines", nargs="+", default=["classical"], metavar="KIND",
                        help="with --grid: the machine models to time (classical, detailed)")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be an integer >= 1, got {args.repeats}")
    if args.grid:
        from gfm_env.experiments.flags import check_out
        from gfm_env.grid import GRIDS, get_grid

        unknown = sorted(set(args.grid) - set(GRIDS))
        if unknown:
            parser.error(f"--grid takes names among {sorted(GRIDS)}, got {unknown}")
        from gfm_env.parameters import MACHINE_KINDS

        bad = sorted(set(args.machines) - set(MACHINE_KINDS))
        if bad:
            parser.error(f"--machines takes kinds among {list(MACHINE_KINDS)}, got {bad}")
        if "detailed" in args.machines and any(not get_grid(name).dyr for name in args.grid):
            parser.error("--machines detailed needs grids with DYR models (ieee68_tf, ieee39, kundur)")
        out = args.out or Path("results/bench_grids.json")
        check_out(parser, out, folder=False)
        main_grids(args.grid, args.repeats, out, tuple(args.machines))
        return
    args.out = args.out or Path("results/bench_sim.json")
    if args.memory_steps < 0:
        parser.error(f"--memory-steps must be an integer >= 0, got {args.memory_steps}")
    from gfm_env.experiments.flags import check_out

    check_out(parser, args.out, folder=False)

    import numba

    import gfm_env
    from gfm_env.scenarios import default_disturbance
    from gfm_env.simulator import get_system, simulate

    system = get_system("S1")
    event = default_disturbance()
    t0 = time.perf_counter()
    simulate(system, event, 0.011)  # compile, or load the cache
    warmup_s = time.perf_counter() - t0

    single_s, traj = _timed(lambda: simulate(system, event, 0.011), args.repeats)
    single_best_s = best_time(lambda: simulate(system, event, 0.011), 3 * args.repeats)
    fev = traj.stats.n_fev
    numpy_s, _ = _timed(lambda: simulate(system, event, 0.011, engine="numpy"), max(1, args.repeats // 5))
    # What bounds the step: calls that hardly move with the tolerance mean stability, not accuracy.
    calls_by_rtol = {f"{rtol:.0e}": simulate(system, event, 0.011, rtol=rtol).stats.n_fev
                     for rtol in (1e-3, 1e-5, 1e-7)}

    batched = {}
    for B in (1, 16, 64, 256):
        mps = np.linspace(*MP_RANGE, B)
        dt, tr = _timed(lambda mps=mps: simulate(system, event, mps), 3 if B < 256 else 2)
        batched[str(B)] = B / dt
    random_rate, random_unstable = random_batch_rate(256)
    random_cached_rate, _ = random_batch_rate(256)  # the same events: their networks now cached

    import gymnasium as gym

    # Env overheads: a vector_entry_point step of 64 envs vs the batched simulation it runs,
    # and one env step vs one simulate call (same gains, same event).
    venv = gym.make_vec(f"gfm_env/DroopTuning-v{gfm_env.LATEST}", num_envs=64, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    actions = np.linspace(-1, 1, 64, dtype=np.float32)[:, None]
    gains = MP_RANGE[0] + 0.5 * (actions[:, 0] + 1) * (MP_RANGE[1] - MP_RANGE[0])
    venv.step(actions)  # references cached
    vec_s, _ = _timed(lambda: venv.step(actions), 2)
    sim64_s, _ = _timed(lambda: simulate(system, event, gains), 2)
    env = gym.make(f"gfm_env/DroopTuning-v{gfm_env.LATEST}")  # the model simulate() runs
    env.reset(seed=0)
    mid = np.zeros(1, dtype=np.float32)
    env_s, _ = _timed(lambda: env.step(mid), args.repeats)
    sim1_s, _ = _timed(lambda: simulate(system, event, 0.0125), args.repeats)

    errors = accuracy()
    memory = memory_growth(args.memory_steps) if args.memory_steps else None
    compile_s = compile_cost()

    result = {
        "single_event_s": single_s,
        "single_event_best_s": single_best_s,
        "derivative_calls_per_event": fev,
        "derivative_calls_by_rtol": calls_by_rtol,
        "us_per_derivative_call": single_s / fev * 1e6,
        "batched_events_per_s": batched,
        "random_batch_256_events_per_s": random_rate,
        "random_batch_256_unstable": random_unstable,
        "random_batch_256_networks_cached_events_per_s": random_cached_rate,
        "max_freq_error_pu": errors,
        "numpy_engine_single_event_s": numpy_s,
        "vector_env_step_64_over_batched_sim": vec_s / sim64_s,
        "single_env_step_overhead": env_s / sim1_s - 1.0,
        "memory": memory,
        "first_call_s": {"this_process": warmup_s, **compile_s},
        "conditions": {"event": event.name, "window_s": 10.0, "threads": numba.get_num_threads(),
                       "threading_layer": numba.threading_layer(),
                       "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
                       "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
                       "gfm_env": gfm_env.__version__},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(args.out)

    print(f"one 10-s S1 event (mp 0.011):  {single_s * 1e3:8.1f} ms   target <= 6 ms "
          f"(median of {args.repeats}; best of {3 * args.repeats}: {single_best_s * 1e3:.1f} ms)")
    print(f"  derivative calls / event:    {fev:8d}      {result['us_per_derivative_call']:.2f} us each")
    print("  calls at rtol " + ", ".join(f"{k}: {v}" for k, v in calls_by_rtol.items())
          + "  (flat: the step is held by stability)")
    print(f"  numpy engine:                {numpy_s * 1e3:8.1f} ms")
    for B, rate in batched.items():
        print(f"batched B={B:>3}:                {rate:8.1f} events/s" + ("   target >= 500" if B == "256" else ""))
    print(f"random-mode batch of 256:      {random_rate:8.1f} events/s   target >= 400 ({random_unstable} unstable)")
    print(f"  the same, networks cached:   {random_cached_rate:8.1f} events/s   (the rest is their Kron reductions)")
    for key, err in errors.items():
        print(f"max frequency error, {key:9}: {err:8.1e} pu   target <= 1e-6 (vs DOP853 at rtol 1e-10)")
    print(f"vector env step (64) / batched simulate: {vec_s / sim64_s:6.3f}   target <= 1.2")
    print(f"single env step overhead over simulate:  {100 * (env_s / sim1_s - 1):+6.1f} %  target <= 5 %")
    if memory:
        print(f"RSS over {memory['steps']} random env steps after {memory['warmup']}: {memory['rss_before_mb']:.0f} -> "
              f"{memory['rss_after_mb']:.0f} MB ({100 * memory['growth']:+.1f} %)   target < 5 %")
    print(f"first call: {compile_s['cold_s']:.1f} s with an empty numba cache, {compile_s['cached_s']:.1f} s cached")
    print(f"wrote {args.out}")
