"""Would an IMEX method beat the explicit engine? ``python scripts/imex_experiment.py``.

The engine's explicit Dormand-Prince 5(4) step is held at its stability limit by the
GFM measurement filters (eigenvalues -100/s to -129/s on the default model): its
derivative calls hardly change with the tolerance. This script integrates the same
right-hand side (:meth:`gfm_env.system.System.derivatives`) with Kennedy and Carpenter's
additive Runge-Kutta ARK4(3)6L[2]SA, the filters' linear decay -x/T implicit (a diagonal,
so every stage solve is a division) and the rest explicit, and prints its steps, derivative
calls and frequency error against SciPy's DOP853 at rtol 1e-10, next to the engine's.

    python scripts/imex_experiment.py [--event pulse] [--rtol 1e-5] [--implicit PQVX] [--norm-explicit-only]

``--implicit`` names the filter blocks treated implicitly: P (TPf), Q (TQf), V (TVf),
X (the P-measurement delay). ``--norm-explicit-only`` leaves those states out of the error
norm (is their error estimate only pessimistic? The frequency error says). A plain numpy
loop: it measures steps, not speed.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy

import numpy as np

# ARK4(3)6L[2]SA, Kennedy & Carpenter, Appl. Numer. Math. 44 (2003) 139-181, table 5.
GAMMA = 1 / 4
C = np.array([0, 1 / 2, 83 / 250, 31 / 50, 17 / 20, 1])
B = np.array([82889 / 524892, 0, 15625 / 83664, 69875 / 102672, -2260 / 8211, 1 / 4])
B_HAT = np.array([4586570599 / 29645900160, 0, 178811875 / 945068544, 814220225 / 1159782912,
                  -3700637 / 11593932, 61727 / 225920])
A_EXPLICIT = np.zeros((6, 6))
A_EXPLICIT[1, :1] = [1 / 2]
A_EXPLICIT[2, :2] = [13861 / 62500, 6889 / 62500]
A_EXPLICIT[3, :3] = [-116923316275 / 2393684061468, -2731218467317 / 15368042101831,
                     9408046702089 / 11113171139209]
A_EXPLICIT[4, :4] = [-451086348788 / 2902428689909, -2682348792572 / 7519795681897,
                     12662868775082 / 11960479115383, 3355817975965 / 11060851509271]
A_EXPLICIT[5, :5] = [647845179188 / 3216320057751, 73281519250 / 8382639484533, 552539513391 / 3454668386233,
                     3354512671639 / 8306763924573, 4040 / 17871]
A_IMPLICIT = np.zeros((6, 6))
A_IMPLICIT[1, :2] = [1 / 4, GAMMA]
A_IMPLICIT[2, :3] = [8611 / 62500, -1743 / 31250, GAMMA]
A_IMPLICIT[3, :4] = [5012029 / 34652500, -654441 / 2922500, 174375 / 388108, GAMMA]
A_IMPLICIT[4, :5] = [15267082809 / 155376265600, -71443401 / 120774400, 730878875 / 902184768, 2285395 / 8070912,
                     GAMMA]
A_IMPLICIT[5] = B
A_IMPLICIT[5, 5] = GAMMA


def check_order_conditions() -> None:
    """The tableau pair satisfies the coupled conditions to order 4 (3 for the embedding)."""
    pairs = [(a1, a2) for a1 in (A_EXPLICIT, A_IMPLICIT) for a2 in (A_EXPLICIT, A_IMPLICIT)]
    conditions = [B.sum() - 1, B @ C - 1 / 2, B @ C**2 - 1 / 3, B @ C**3 - 1 / 4,
                  B_HAT.sum() - 1, B_HAT @ C - 1 / 2, B_HAT @ C**2 - 1 / 3]
    for A in (A_EXPLICIT, A_IMPLICIT):
        conditions += [A.sum(axis=1) - C, B @ A @ C - 1 / 6, B_HAT @ A @ C - 1 / 6, B @ (C * (A @ C)) - 1 / 8,
                       B @ A @ C**2 - 1 / 12]
    conditions += [B @ a1 @ a2 @ C - 1 / 24 for a1, a2 in pairs]
    worst = max(float(np.max(np.abs(c))) for c in conditions)
    if worst > 1e-12:
        raise AssertionError(f"ARK4(3)6L[2]SA tableau off by {worst:.1e}")


def integrate(system, event, mp: float, implicit: str, rtol: float, atol: float = 1e-8, t_end: float = 10.0,
              dt_out: float = 0.01, norm_explicit_only: bool = False) -> dict[str, object]:
    """The event with the ARK pair (numpy; the filters in ``implicit`` implicit, and left
    out of the error norm with ``norm_explicit_only``)."""
    from gfm_env.devices import PF, PMT, QF, TPF, TQF, TVF, VF, XPM

    _, _, sc = system.params
    ns, ng, n = system.n_sg, system.n_gfm, system.n_states
    L = np.zeros(n)  # the implicit part: -1/T on the chosen filter states
    for block, T, key in ((PF, sc[TPF], "P"), (QF, sc[TQF], "Q"), (VF, sc[TVF], "V"), (XPM, sc[PMT], "X")):
        if key in implicit and T > 0:
            L[2 * ns + block * ng:2 * ns + (block + 1) * ng] = -1.0 / T
    gains = np.full((1, ng), mp)
    calls = 0

    def f(y: np.ndarray, Y: np.ndarray) -> np.ndarray:
        nonlocal calls
        calls += 1
        return system.derivatives(y[None], Y, gains)[0]

    t_out = np.linspace(0.0, t_end, int(round(t_end / dt_out)) + 1)
    X = np.empty((len(t_out), n))
    X[0] = y = system.x0.copy()
    t, h, steps, rejected = 0.0, 1e-3, 0, 0
    for t1 in sorted({b for b in event.breakpoints() if b < t_end} | {t_end}):
        Y = system.network_at(event, 0.5 * (t + t1))
        f0 = f(y, Y)
        while t < t1 - 1e-12:
            h = min(h, t1 - t)
            K, stages = np.empty((6, n)), [y]
            K[0] = f0
            for i in range(1, 6):
                rhs = y + h * sum(A_EXPLICIT[i, j] * (K[j] - L * stages[j]) + A_IMPLICIT[i, j] * L * stages[j]
                                  for j in range(i))
                stages.append(rhs / (1.0 - h * GAMMA * L))
                K[i] = f(stages[i], Y)
            y_new = y + h * (B @ K)
            scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
            if norm_explicit_only:
                scale[L != 0.0] = np.inf
            err = float(np.sqrt(np.mean((h * ((B - B_HAT) @ K) / scale) ** 2)))
            if err > 1.0:
                rejected += 1
                h *= max(0.2, 0.9 * err ** -0.25)
                continue
            f1 = f(y_new, Y)
            for k in np.nonzero((t_out > t + 1e-12) & (t_out <= t + h + 1e-12))[0]:  # cubic Hermite
                s = (t_out[k] - t) / h
                X[k] = ((2 * s**3 - 3 * s**2 + 1) * y + (s**3 - 2 * s**2 + s) * h * f0
                        + (3 * s**2 - 2 * s**3) * y_new + (s**3 - s**2) * h * f1)
            t, y, f0, steps = t + h, y_new, f1, steps + 1
            h *= min(5.0, 0.9 * err ** -0.25) if err > 0 else 5.0
        t = t1
    return {"steps": steps, "rejected": rejected, "calls": calls, "dw_sg": X[:, ns:2 * ns],
            "dw_gfm": system.gfm_omega(X, gains)}


def main(argv: list[str] | None = None) -> None:
    from gfm_env.reference import reference_events, reference_simulation
    from gfm_env.simulator import get_system, simulate

    events = reference_events()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--event", choices=sorted(events), default="pulse")
    parser.add_argument("--rtol", type=float, default=1e-5)
    parser.add_argument("--implicit", default="PQVX", help="filter blocks treated implicitly, from P, Q, V, X")
    parser.add_argument("--mp", type=float, default=0.011)
    parser.add_argument("--norm-explicit-only", action="store_true", help="leave the implicit states out of the "
                        "error norm")
    args = parser.parse_args(argv)
    if set(args.implicit) - set("PQVX") or not 0 < args.rtol < 1:
        parser.error(f"--implicit takes letters from PQVX and --rtol lies in (0, 1); got {args.implicit!r}, "
                     f"{args.rtol}")
    check_order_conditions()
    system, event = get_system("S1"), events[args.event]
    ref = reference_simulation(system, event, args.mp)
    ark = integrate(system, event, args.mp, args.implicit, args.rtol, norm_explicit_only=args.norm_explicit_only)
    engine = simulate(system, event, args.mp, rtol=args.rtol)

    def error(sg: np.ndarray, gfm: np.ndarray) -> float:
        return float(max(np.max(np.abs(sg - ref["dw_sg"])), np.max(np.abs(gfm - ref["dw_gfm"]))))

    print(f"{event.name}, S1, mp {args.mp}, rtol {args.rtol}")
    norm = ", out of the norm" if args.norm_explicit_only else ""
    print(f"  ARK4(3)6L[2]SA, {args.implicit} implicit{norm}: {ark['steps']:5d} steps ({ark['rejected']} rejected), "
          f"{ark['calls']:6d} derivative calls, max frequency error {error(ark['dw_sg'], ark['dw_gfm']):.1e} pu")
    print(f"  engine, Dormand-Prince 5(4):     {engine.stats.n_steps:5d} steps ({engine.stats.n_rejected} rejected), "
          f"{engine.stats.n_fev:6d} derivative calls, max frequency error "
          f"{error(engine.dw_sg[0], engine.dw_gfm[0]):.1e} pu")


if __name__ == "__main__":
    main()
