"""Does the engine still compute the same numbers, bit for bit? (A compiled-core refactor's invariant.)

Simulates a spread of events through every path of the solver and saves every output array
(``--save``), or compares with a saved file (``--against``, exit 1 on any difference):

- 6 random events per topology S1-S4 at gains across the paper's range, frequencies and step counters;
- the four model presets on a line trip, the default pulse and a 30 % pulse, full records
  (P, Q, |V|, the count of current-limited units: the default and ``limited`` presets drive
  up to 34 of the 35 units into the limit);
- per-row Q-V droop (``gfm={"mq": ...}``), a fixed step, a gain per GFM, an unstable event;
- the divergence test and the GFM frequencies of a batch of states.

Bitwise holds within one machine (numba builds for the host CPU); across machines compare
with ``--rtol`` (docs/reproducibility.md). Usage::

    python scripts/check_engine.py --save results/engine_before.npz
    python scripts/check_engine.py --against results/engine_before.npz
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy

import numpy as np

from gfm_env.paper import MP_RANGE
from gfm_env.parameters import PRESETS, preset
from gfm_env.scenarios import DisturbanceSampler, default_disturbance, fig5_disturbance, load_pulse
from gfm_env.simulator import get_system, simulate


def engine_outputs() -> dict[str, np.ndarray]:
    """Every array of the spread of simulations the module docstring lists."""
    out: dict[str, np.ndarray] = {}
    rng = np.random.default_rng(3)
    sampler = DisturbanceSampler()
    for topology in ("S1", "S2", "S3", "S4"):
        events = [sampler.sample(rng, topology) for _ in range(6)]
        tr = simulate(get_system(topology), events, np.linspace(*MP_RANGE, 6), t_end=10.0)
        out[f"{topology}_dw_gfm"], out[f"{topology}_dw_sg"], out[f"{topology}_t_fail"] = tr.dw_gfm, tr.dw_sg, tr.t_fail
        out[f"{topology}_steps"] = np.array([tr.stats.n_steps, tr.stats.n_rejected, tr.stats.n_fev])
    for name in PRESETS:
        tr = simulate(get_system("S1", preset(name)), [fig5_disturbance(), default_disturbance(), load_pulse(0.3)],
                      [0.011, 0.02, 0.05], t_end=8.0, record="full")
        for key in ("dw_gfm", "dw_sg", "P_gfm", "Q_gfm", "V_gfm", "n_limited", "t_fail"):
            out[f"{name}_{key}"] = getattr(tr, key)
    system = get_system("S1")
    out["mq_rows"] = simulate(system, default_disturbance(), [0.011, 0.011], gfm={"mq": np.array([0.02, 0.08])},
                              t_end=6.0).dw_gfm
    out["fixed_step"] = simulate(system, default_disturbance(), 0.011, fixed_step=2e-3, t_end=3.0, record="full").P_gfm
    out["per_gfm"] = simulate(system, default_disturbance(), np.random.default_rng(1).uniform(*MP_RANGE, (3, 35)),
                              t_end=5.0).dw_gfm
    tr = simulate(system, load_pulse(3.0), 0.03, t_end=10.0)
    out["unstable_t_fail"], out["unstable_dw_gfm"] = tr.t_fail, tr.dw_gfm
    states = np.stack([system.x0, system.x0 * 50.0])
    out["is_bad"], out["gfm_omega"] = system.is_bad(states), system.gfm_omega(states * [[1.0], [0.02]], 0.011)
    return out


def compare(before: dict[str, np.ndarray], now: dict[str, np.ndarray], rtol: float) -> list[str]:
    """The arrays that differ (beyond ``rtol``; 0: bit for bit), each with its largest difference."""
    differ = []
    for key in sorted(set(before) | set(now)):
        if key not in before or key not in now:
            differ.append(f"{key}: {'missing now' if key not in now else 'new'}")
            continue
        a, b = np.asarray(before[key], dtype=float), np.asarray(now[key], dtype=float)
        same = a.shape == b.shape and (np.array_equal(a, b, equal_nan=True) if rtol == 0 else
                                       np.allclose(a, b, rtol=rtol, atol=0.0, equal_nan=True))
        if not same:
            gap = np.nanmax(np.abs(a - b)) if a.shape == b.shape else float("nan")
            differ.append(f"{key}: shape {a.shape} vs {b.shape}, largest difference {gap:.3g}")
    return differ


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", type=Path, help="write the outputs here (.npz)")
    group.add_argument("--against", type=Path, help="compare with these saved outputs")
    parser.add_argument("--rtol", type=float, default=0.0, help="relative tolerance (0: bit for bit)")
    args = parser.parse_args()
    if not (np.isfinite(args.rtol) and args.rtol >= 0):
        parser.error(f"--rtol must be a finite number >= 0, got {args.rtol}")
    if args.against is not None and not args.against.is_file():
        parser.error(f"--against: no saved outputs at {args.against}")
    now = engine_outputs()
    if args.save is not None:
        args.save.parent.mkdir(parents=True, exist_ok=True)
        np.savez(args.save, **now)
        print(f"{len(now)} arrays -> {args.save}")
        return
    with np.load(args.against) as saved:
        differ = compare(dict(saved), now, args.rtol)
    for line in differ:
        print(f"differs: {line}")
    print(f"{len(now)} arrays, {len(differ)} differ from {args.against}")
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
