"""Write tests/data/reference_trajectory.npz: the known-good trajectories the engine is held to.

SciPy's DOP853 at rtol 1e-10, atol 1e-12 (:mod:`gfm_env.reference`) on the four events of
:func:`gfm_env.reference.reference_events` in S1 at mp = 0.011, sampled every 0.05 s: the
SG centre-of-inertia and the 35 GFM frequency deviations [pu]. Rerun only when the model
changes on purpose, and say so in the commit. Usage::

    python scripts/make_reference.py [--out tests/data/reference_trajectory.npz]
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, batched work

import argparse
from pathlib import Path

import numpy as np

from gfm_env.reference import reference_events, reference_simulation
from gfm_env.simulator import get_system

MP, T_END, EVERY = 0.011, 10.0, 5  # gain [pu], window [s], keep every 5th 10-ms sample


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "tests" / "data"
                        / "reference_trajectory.npz")
    args = parser.parse_args()
    system = get_system("S1")
    arrays = {"mp": np.float64(MP), "t": None}
    for key, event in reference_events().items():
        ref = reference_simulation(system, event, MP, t_end=T_END)
        arrays["t"] = ref["t"][::EVERY]
        arrays[f"{key}_coi"] = ref["dw_coi"][::EVERY]
        arrays[f"{key}_gfm"] = ref["dw_gfm"][::EVERY]
        print(f"{key}: {event.name}, {int(ref['n_fev'])} derivative calls")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **arrays)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1024:.0f} KB)")


if __name__ == "__main__":
    main()
