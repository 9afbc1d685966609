"""Would another Runge-Kutta method beat the engine's? ``python scripts/integrator_experiment.py``.

The engine's explicit Dormand-Prince 5(4) step is held near its stability limit by the
GFM measurement filters (real eigenvalues -123/s to -137/s on the default model): its
derivative calls hardly change with the tolerance. This script integrates the same
right-hand side (:meth:`gfm_env.system.System.derivatives`) with one of three other
methods and prints its steps, derivative calls and frequency error against SciPy's DOP853
at rtol 1e-10, next to the engine's:

- ``ark``: Kennedy and Carpenter's additive Runge-Kutta ARK4(3)6L[2]SA, the filters'
  linear decay -x/T implicit (a diagonal, so every stage solve is a division) and the
  rest explicit;
- ``ssp104``: Ketcheson's explicit SSPRK(10,4), whose stability interval is four times
  Dormand-Prince's (its stable step on the model's spectrum is printed next to the
  engine's), with an embedded 3rd-order pair for the step control;
- ``dop853``: SciPy's DOP853 (8th order, the same stable step per call as Dormand-Prince).

    python scripts/integrator_experiment.py [--method ark] [--event pulse] [--rtol 1e-5] [--implicit PQVX]
                                            [--norm-explicit-only]

``--implicit`` (``ark`` only) names the filter blocks treated implicitly: P (TPf), Q (TQf),
V (TVf), X (the P-measurement delay). ``--norm-explicit-only`` leaves those states out of
the error norm (is their error estimate only pessimistic? The frequency error says). A
plain numpy loop: it measures steps, not speed.
"""

from __future__ import annotations

import argparse
import os
from typing import NamedTuple

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy

import numpy as np


class Pair(NamedTuple):
    """An (additive) Runge-Kutta pair: explicit and implicit tableaux (the implicit one all
    zero for an explicit method, its diagonal ``gamma``), weights and embedded weights;
    the embedding has order ``embedded_order``."""

    name: str
    a_explicit: np.ndarray
    a_implicit: np.ndarray
    b: np.ndarray
    b_hat: np.ndarray
    gamma: float
    embedded_order: int

    @property
    def c(self) -> np.ndarray:
        return self.a_explicit.sum(axis=1)


def ark436() -> Pair:
    """ARK4(3)6L[2]SA, Kennedy & Carpenter, Appl. Numer. Math. 44 (2003) 139-181, table 5."""
    gamma = 1 / 4
    b = np.array([82889 / 524892, 0, 15625 / 83664, 69875 / 102672, -2260 / 8211, 1 / 4])
    b_hat = np.array([4586570599 / 29645900160, 0, 178811875 / 945068544, 814220225 / 1159782912,
                      -3700637 / 11593932, 61727 / 225920])
    ae = np.zeros((6, 6))
    ae[1, :1] = [1 / 2]
    ae[2, :2] = [13861 / 62500, 6889 / 62500]
    ae[3, :3] = [-116923316275 / 2393684061468, -2731218467317 / 15368042101831, 9408046702089 / 11113171139209]
    ae[4, :4] = [-451086348788 / 2902428689909, -2682348792572 / 7519795681897, 12662868775082 / 11960479115383,
                 3355817975965 / 11060851509271]
    ae[5, :5] = [647845179188 / 3216320057751, 73281519250 / 8382639484533, 552539513391 / 3454668386233,
                 3354512671639 / 8306763924573, 4040 / 17871]
    ai = np.zeros((6, 6))
    ai[1, :2] = [1 / 4, gamma]
    ai[2, :3] = [8611 / 62500, -1743 / 31250, gamma]
    ai[3, :4] = [5012029 / 34652500, -654441 / 2922500, 174375 / 388108, gamma]
    ai[4, :5] = [15267082809 / 155376265600, -71443401 / 120774400, 730878875 / 902184768, 2285395 / 8070912, gamma]
    ai[5] = b
    ai[5, 5] = gamma
    return Pair("ARK4(3)6L[2]SA", ae, ai, b, b_hat, gamma, 3)


def ssp104() -> Pair:
    """SSPRK(10,4), Ketcheson, SIAM J. Sci. Comput. 30 (2008) 2113-2136, from its low-storage
    form; the embedding is the smallest-norm weights of order 3 that leave out the last
    stage (so it differs from the method, whose weights are all 1/10)."""
    s = 10
    a = np.zeros((s, s))
    q1, q2 = np.zeros(s), np.zeros(s)  # each register's weights on h K_j (its weight on y_n is 1)
    for i in range(5):
        a[i], q1 = q1, q1 + np.eye(s)[i] / 6
    q2 = q2 / 25 + 9 / 25 * q1
    q1 = 15 * q2 - 5 * q1
    for i in range(5, 9):
        a[i], q1 = q1, q1 + np.eye(s)[i] / 6
    a[9] = q1
    b = q2 + 3 / 5 * q1 + np.eye(s)[9] / 10
    c = a.sum(axis=1)
    order3 = np.array([np.ones(s), c, c**2, a @ c])[:, :9]
    b_hat = np.zeros(s)
    b_hat[:9] = np.linalg.lstsq(order3, np.array([1, 1 / 2, 1 / 3, 1 / 6]), rcond=None)[0]
    return Pair("SSPRK(10,4)", a, np.zeros((s, s)), b, b_hat, 0.0, 3)


def check_order_conditions(pair: Pair) -> None:
    """The pair satisfies the (coupled) conditions to order 4, its embedding to order 3."""
    b, b_hat, c = pair.b, pair.b_hat, pair.c
    tableaux = (pair.a_explicit, pair.a_implicit) if pair.gamma else (pair.a_explicit,)
    conditions = [b.sum() - 1, b @ c - 1 / 2, b @ c**2 - 1 / 3, b @ c**3 - 1 / 4,
                  b_hat.sum() - 1, b_hat @ c - 1 / 2, b_hat @ c**2 - 1 / 3]
    for a in tableaux:
        conditions += [a.sum(axis=1) - c, b @ a @ c - 1 / 6, b_hat @ a @ c - 1 / 6, b @ (c * (a @ c)) - 1 / 8,
                       b @ a @ c**2 - 1 / 12]
    conditions += [b @ a1 @ a2 @ c - 1 / 24 for a1 in tableaux for a2 in tableaux]
    worst = max(float(np.max(np.abs(x))) for x in conditions)
    if worst > 1e-12:
        raise AssertionError(f"{pair.name} tableau off by {worst:.1e}")


def stable_step(a: np.ndarray, b: np.ndarray, lam: np.ndarray) -> float:
    """Largest h with |R(h λ)| <= 1 for every eigenvalue λ (R: the explicit method's
    stability function), by bisection [s]."""
    s = len(b)

    def stable(h: float) -> bool:
        R = [1 + z * b @ np.linalg.solve(np.eye(s) - z * a, np.ones(s)) for z in h * lam]
        return bool(np.all(np.abs(R) <= 1 + 1e-12))

    lo, hi = 0.0, 1.0
    while hi - lo > 1e-5:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def spectrum(system) -> np.ndarray:
    """Eigenvalues at equilibrium at the ends and the middle of the gain range, without the
    angle reference (0) and the limiter integrators' kinks (below -1000/s, finite-difference
    artefacts)."""
    from gfm_env.linear import jacobian
    from gfm_env.paper import MP_RANGE

    gains = (MP_RANGE[0], 0.5 * (MP_RANGE[0] + MP_RANGE[1]), MP_RANGE[1])
    lam = np.concatenate([np.linalg.eigvals(jacobian(system, mp)) for mp in gains])
    return lam[(np.abs(lam) > 1e-6) & (lam.real > -1000)]


def integrate(system, event, mp: float, pair: Pair, implicit: str, rtol: float, atol: float = 1e-8,
              t_end: float = 10.0, dt_out: float = 0.01, norm_explicit_only: bool = False) -> dict[str, object]:
    """The event with ``pair`` (numpy; the filters in ``implicit`` implicit, and left out of
    the error norm with ``norm_explicit_only``), cubic Hermite output."""
    from gfm_env.devices import GFM_STATES, PF, PMT, QF, TPF, TQF, TVF, VF, XPM

    _, _, sc = system.params
    n = system.n_states
    L = np.zeros(n)  # the implicit part: -1/T on the chosen filter states
    for block, T, key in ((PF, sc[TPF], "P"), (QF, sc[TQF], "Q"), (VF, sc[TVF], "V"), (XPM, sc[PMT], "X")):
        if key in implicit and T > 0:
            L[system.layout.block("gfm", GFM_STATES[block])] = -1.0 / T
    gains = np.full((1, system.n_gfm), mp)
    ae, ai, gamma, n_st = pair.a_explicit, pair.a_implicit, pair.gamma, len(pair.b)
    exponent = -1.0 / (pair.embedded_order + 1)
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
            K, stages = np.empty((n_st, n)), [y]
            K[0] = f0
            for i in range(1, n_st):
                rhs = y + h * sum(ae[i, j] * (K[j] - L * stages[j]) + ai[i, j] * L * stages[j] for j in range(i))
                stages.append(rhs / (1.0 - h * gamma * L))
                K[i] = f(stages[i], Y)
            y_new = y + h * (pair.b @ K)
            scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
            if norm_explicit_only:
                scale[L != 0.0] = np.inf
            err = float(np.sqrt(np.mean((h * ((pair.b - pair.b_hat) @ K) / scale) ** 2)))
            if err > 1.0:
                rejected += 1
                h *= max(0.2, 0.9 * err ** exponent)
                continue
            f1 = f(y_new, Y)
            for k in np.nonzero((t_out > t + 1e-12) & (t_out <= t + h + 1e-12))[0]:  # cubic Hermite
                s = (t_out[k] - t) / h
                X[k] = ((2 * s**3 - 3 * s**2 + 1) * y + (s**3 - 2 * s**2 + s) * h * f0
                        + (3 * s**2 - 2 * s**3) * y_new + (s**3 - s**2) * h * f1)
            t, y, f0, steps = t + h, y_new, f1, steps + 1
            h *= min(5.0, 0.9 * err ** exponent) if err > 0 else 5.0
        t = t1
    return {"steps": steps, "rejected": rejected, "calls": calls, "dw_sg": X[:, system.layout.block("sg", "domega")],
            "dw_gfm": system.gfm_omega(X, gains)}


def main(argv: list[str] | None = None) -> None:
    from gfm_env.integrate import DP_B
    from gfm_env.reference import reference_events, reference_simulation
    from gfm_env.simulator import get_system, simulate
    from gfm_env.solver import TABLEAU_A

    events = reference_events()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", choices=("ark", "ssp104", "dop853"), default="ark")
    parser.add_argument("--event", choices=sorted(events), default="pulse")
    parser.add_argument("--rtol", type=float, default=1e-5)
    parser.add_argument("--implicit", default=None, help="filter blocks treated implicitly (ark only), from P, Q, "
                        "V, X; default PQVX")
    parser.add_argument("--mp", type=float, default=0.011)
    parser.add_argument("--norm-explicit-only", action="store_true", help="leave the implicit states out of the "
                        "error norm (ark only)")
    args = parser.parse_args(argv)
    if args.method != "ark" and (args.implicit is not None or args.norm_explicit_only):
        parser.error(f"--implicit and --norm-explicit-only apply to --method ark only, not {args.method!r}")
    implicit = "PQVX" if args.implicit is None else args.implicit
    if set(implicit) - set("PQVX") or not 0 < args.rtol < 1:
        parser.error(f"--implicit takes letters from PQVX and --rtol lies in (0, 1); got {implicit!r}, {args.rtol}")
    system, event = get_system("S1"), events[args.event]
    ref = reference_simulation(system, event, args.mp)

    def error(sg: np.ndarray, gfm: np.ndarray) -> float:
        return float(max(np.max(np.abs(sg - ref["dw_sg"])), np.max(np.abs(gfm - ref["dw_gfm"]))))

    print(f"{event.name}, S1, mp {args.mp}, rtol {args.rtol}")
    if args.method == "dop853":
        run = reference_simulation(system, event, args.mp, rtol=args.rtol, atol=1e-8)
        print(f"  SciPy DOP853:                {int(run['n_fev']):6d} derivative calls, max frequency error "
              f"{error(run['dw_sg'], run['dw_gfm']):.1e} pu")
    else:
        pair = ark436() if args.method == "ark" else ssp104()
        check_order_conditions(pair)
        if args.method == "ark":
            label = f"{pair.name}, {implicit} implicit" + (", out of the norm" if args.norm_explicit_only else "")
        else:
            lam = spectrum(system)
            print(f"  stable step on the spectrum (real parts down to {lam.real.min():.0f}/s, |imaginary| up to "
                  f"{np.abs(lam.imag).max():.0f} rad/s): Dormand-Prince "
                  f"{1e3 * stable_step(TABLEAU_A, DP_B[:6], lam):.1f} ms, "
                  f"{pair.name} {1e3 * stable_step(pair.a_explicit, pair.b, lam):.1f} ms, its embedding "
                  f"{1e3 * stable_step(pair.a_explicit, pair.b_hat, lam):.1f} ms")
            label = pair.name
        run = integrate(system, event, args.mp, pair, implicit if args.method == "ark" else "", args.rtol,
                        norm_explicit_only=args.norm_explicit_only)
        print(f"  {label + ':':29s}{run['steps']:5d} steps ({run['rejected']} rejected), {run['calls']:6d} "
              f"derivative calls, max frequency error {error(run['dw_sg'], run['dw_gfm']):.1e} pu")
    engine = simulate(system, event, args.mp, rtol=args.rtol)
    print(f"  {'engine, Dormand-Prince 5(4):':29s}{engine.stats.n_steps:5d} steps ({engine.stats.n_rejected} "
          f"rejected), {engine.stats.n_fev:6d} derivative calls, max frequency error "
          f"{error(engine.dw_sg[0], engine.dw_gfm[0]):.1e} pu")


if __name__ == "__main__":
    main()
