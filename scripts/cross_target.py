"""How far the numbers move when the code runs on another CPU: measured on this one.

numba compiles the engine for the host's instruction set, with fastmath (reassociation
and contraction), and numpy and OpenBLAS pick SIMD kernels for the CPU at run time. So
the same seed gives bitwise the same numbers on one machine, and numbers that differ in
round-off on another. This script runs the quantities the stored-reference tests and the
tracked benchmark results hold (fixed-action env rewards, the stored trajectories, the
oracle's J* and gain) in one subprocess per *target*, each a foreign CPU emulated here:

- ``host``: as installed;
- ``generic``: numba compiling for baseline x86-64 (SSE2, no FMA, no AVX);
- ``nehalem`` / ``haswell``: numba for those CPUs (SSE4.2; AVX2 + FMA);
- ``foreign``: ``generic`` plus OpenBLAS's Prescott kernels and numpy's SIMD dispatch cut
  to the baseline, a machine that shares nothing with this one but the code;
- ``nofastmath``: this host with the engine compiled without any fastmath flag
  (``GFM_ENV_FASTMATH=0``), and ``nofastmath-generic`` / ``nofastmath-foreign``, the same
  for those targets: whether strict IEEE compilation alone makes targets agree bit for bit.

Each target gets its own numba cache entry (numba keys the cache on the CPU name and
features) and is run twice, so the measured process loads the engine from the cache as
every process but the first does (:func:`gfm_env.solver.ensure_compiled`). The output
(``results/cross_target.json``) has every quantity per target and, per quantity, the
largest absolute and relative difference from ``host``; the timing of one event per
target is printed beside it (best of 30). Usage::

    python scripts/cross_target.py [--targets host generic foreign nofastmath nofastmath-generic]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Environment of each emulated target.
TARGETS: dict[str, dict[str, str]] = {
    "host": {},
    "generic": {"NUMBA_CPU_NAME": "generic"},
    "nehalem": {"NUMBA_CPU_NAME": "nehalem"},
    "haswell": {"NUMBA_CPU_NAME": "haswell"},
    "foreign": {"NUMBA_CPU_NAME": "generic", "OPENBLAS_CORETYPE": "Prescott",
                "NPY_DISABLE_CPU_FEATURES": "SSE3 SSSE3 SSE41 POPCNT SSE42 AVX F16C FMA3 AVX2 AVX512F AVX512CD "
                                            "AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR"},
    "nofastmath": {"GFM_ENV_FASTMATH": "0"},
    "nofastmath-generic": {"GFM_ENV_FASTMATH": "0", "NUMBA_CPU_NAME": "generic"},
}
TARGETS["nofastmath-foreign"] = {**TARGETS["foreign"], "GFM_ENV_FASTMATH": "0"}

#: The measurement, run in each target's subprocess; prints one JSON object.
PROBE = r"""
import json, time, warnings
import numpy as np
import gymnasium as gym
import gfm_env
from gfm_env.reference import reference_events
from gfm_env.simulator import get_system, simulate
from gfm_env.experiments.oracle import CostTable
from gfm_env.config import make_config
from gfm_env.env import event_plan

out = {}
recorded = json.loads(open("tests/data/v1_rewards.json").read())
for env_id, rewards in recorded.items():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(env_id)
    env.reset(seed=3)
    out[f"reward {env_id}"] = [float(env.step(np.full(env.action_space.shape, -0.9 + 0.3 * k, dtype=np.float32))[1])
                               for k in range(len(rewards))]
stored = np.load("tests/data/reference_trajectory.npz")
for key, ev in reference_events().items():
    tr = simulate(get_system("S1"), ev, 0.011)
    out[f"trajectory {key} coi"] = tr.dw_coi[0, ::5].tolist()
    out[f"trajectory {key} gfm"] = tr.dw_gfm[0, ::5].ravel().tolist()
cfg = make_config(schedule="random", disturbance="random", penalty="capped", n_events=12)
plan = event_plan(cfg, 1000)
optima = CostTable(cfg).optimum(plan)
out["oracle J*"] = [o.J for o in optima]
out["oracle mp*"] = [o.mp for o in optima]
system, ev = get_system("S1"), reference_events()["pulse"]
times = []
for _ in range(30):
    t0 = time.perf_counter(); simulate(system, ev, 0.011); times.append(time.perf_counter() - t0)
out["one pulse best of 30 [ms]"] = 1e3 * min(times)
print("JSON" + json.dumps(out))
"""


def run_target(name: str, scratch: Path) -> dict:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", **TARGETS[name]}
    if env.get("GFM_ENV_FASTMATH") == "0":  # numba's cache does not key on the flags: a folder of their own
        env["NUMBA_CACHE_DIR"] = str(scratch / "numba_cache_nofastmath")
    for _ in range(2):  # the first run may compile; the second loads from the cache
        res = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env=env, capture_output=True, text=True,
                             timeout=1800)
        if res.returncode != 0:
            raise RuntimeError(f"target {name} failed:\n{res.stderr[-3000:]}")
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("JSON"))
    return json.loads(line[4:])


TIMING = r"""
import time
from gfm_env.reference import reference_events
from gfm_env.simulator import get_system, simulate
system, ev = get_system("S1"), reference_events()["pulse"]
simulate(system, ev, 0.011)
times = []
for _ in range(40):
    t0 = time.perf_counter(); simulate(system, ev, 0.011); times.append(time.perf_counter() - t0)
print("BEST", 1e3 * min(times))
"""


def timing(names: list[str], rounds: int, scratch: Path) -> dict[str, list[float]]:
    """Best of 40 pulses [ms] per process, the targets' processes run in turn ``rounds`` times
    (so the machine's drift hits every target alike)."""
    out: dict[str, list[float]] = {n: [] for n in names}
    for _ in range(rounds):
        for name in names:
            env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", **TARGETS[name]}
            if env.get("GFM_ENV_FASTMATH") == "0":
                env["NUMBA_CACHE_DIR"] = str(scratch / "numba_cache_nofastmath")
            res = subprocess.run([sys.executable, "-c", TIMING], cwd=ROOT, env=env, capture_output=True, text=True,
                                 timeout=1800, check=True)
            out[name].append(float(res.stdout.split("BEST")[-1]))
    return out


def differences(base: dict, other: dict) -> dict[str, dict[str, float]]:
    """Per quantity: the largest absolute and relative difference, and how many values differ."""
    import numpy as np

    out = {}
    for key, ref in base.items():
        if key.startswith("one pulse"):
            continue
        a, b = np.asarray(ref, float), np.asarray(other[key], float)
        diff = np.abs(a - b)
        scale = np.maximum(np.abs(a), 1e-300)
        out[key] = {"max_abs": float(diff.max()), "max_rel": float((diff / scale).max()),
                    "n_differ": int((a != b).sum()), "n": int(a.size)}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", nargs="+", default=["host", "generic", "haswell", "foreign", "nofastmath",
                                                         "nofastmath-generic", "nofastmath-foreign"],
                        choices=list(TARGETS))
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "cross_target.json")
    parser.add_argument("--timing-rounds", type=int, default=5, help="rounds of the side-by-side timing (0: none)")
    args = parser.parse_args()
    if args.timing_rounds < 0:
        parser.error(f"--timing-rounds must be >= 0, got {args.timing_rounds}")
    targets = list(dict.fromkeys(["host", *args.targets]))
    values = {}
    scratch = args.out.parent / "cross_target_scratch"
    shutil.rmtree(scratch, ignore_errors=True)  # a strict build compiled from today's sources
    for name in targets:
        values[name] = run_target(name, scratch)
        print(f"{name}: one pulse {values[name]['one pulse best of 30 [ms]']:.2f} ms (best of 30)", flush=True)
    report = {"targets": {t: TARGETS[t] for t in targets}, "values": values,
              "vs_host": {t: differences(values["host"], values[t]) for t in targets if t != "host"}}
    for other in ("nofastmath-generic", "nofastmath-foreign"):
        if {"nofastmath", other} <= set(targets):
            report["vs_host"][f"{other} vs nofastmath"] = differences(values["nofastmath"], values[other])
    if args.timing_rounds and "nofastmath" in targets:
        report["timing_ms"] = timing(["host", "nofastmath"], args.timing_rounds, scratch)
        for name, ms in report["timing_ms"].items():
            print(f"{name}: one pulse, best of 40 per process, {args.timing_rounds} processes in turn: "
                  f"{min(ms):.2f} ms best, {sorted(ms)[len(ms) // 2]:.2f} ms median")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1))
    for target, per in report["vs_host"].items():
        print(f"\n{target}:")
        for key, d in per.items():
            print(f"  {key:45s} max abs {d['max_abs']:.2e}  max rel {d['max_rel']:.2e}  "
                  f"({d['n_differ']}/{d['n']} differ)")
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
