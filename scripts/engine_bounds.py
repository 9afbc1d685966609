"""What bounds the engine's speed? ``python scripts/engine_bounds.py``.

Four measurements behind the README's "Speed and accuracy" section: three of an idea for a
faster engine that the numbers rule out, and the budget any faster engine has to cut:

1. **Larger steps.** Dormand-Prince at fixed steps against SciPy's DOP853 at rtol 1e-10
   (the tests' reference), next to the adaptive engine: is the step held by stability
   alone, or would a method with a larger stability region also need small steps?
2. **Rows in lockstep** (a "lane kernel": W rows advanced together, so that the rows'
   shared network product Y E becomes a matrix product Y [E_1 ... E_W]). The product's
   cost per row, the S1 reduced matrix against W = 1 (the engine's product) to 16 rows.
3. **Vectorised sine and cosine.** libm's sin and cos against a branch-free polynomial pair
   (fdlibm's reduction and kernels) on the 51 source angles of a derivative call.
4. **Where an event's time goes.** Each piece of the engine's step (the derivative call,
   the error estimate, the stage sums, the limiter modes, the divergence test, an output
   sample) timed alone at the equilibrium state, times its count on the pulse, against
   the whole event: what any faster engine has to cut.

Standalone: the lockstep product and the polynomial pair are written here, not in the
package, because the engine does not use them. Timings are the best of 7 repeats; this
VM's speed varies by about 30 % from run to run.
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy

import numpy as np
from numba import njit

from gfm_env.devices import FASTMATH, N_MODES
from gfm_env.experiments.bench_sim import best_time
from gfm_env.integrate import DP_B
from gfm_env.interface import N_NET, matvec, rhs
from gfm_env.model import ANGLE_LIMIT, OMEGA_LIMIT, Model, Network, Record, dense_ranges, diverged, record, workspace
from gfm_env.modes import project, switch_fraction, update_modes
from gfm_env.reference import reference_events, reference_simulation
from gfm_env.simulator import get_system, simulate
from gfm_env.solver import TABLEAU_A, combine_stages, dense_sample, error_terms

MP = 0.011


def best_us(repeat, N: int, *args, repeats: int = 7) -> float:
    """Best time of ``repeat(N, *args)`` (a compiled loop of N calls) over ``repeats``, per call [µs]."""
    repeat(N, *args)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        repeat(N, *args)
        best = min(best, time.perf_counter() - t0)
    return best / N * 1e6


def fixed_steps(keys: tuple[str, ...], steps: tuple[float, ...]) -> None:
    system = get_system("S1")
    print("1. Dormand-Prince at fixed steps: max GFM frequency error against DOP853 (rtol 1e-10) [pu]")
    for key in keys:
        event = reference_events()[key]
        ref = reference_simulation(system, event, MP)["dw_gfm"]
        tr = simulate(system, event, MP)
        err = np.max(np.abs(tr.dw_gfm[0] - ref))
        print(f"   {key:10s} adaptive (rtol 1e-5): {tr.stats.n_fev:6d} calls, error {err:.1e}")
        for h in steps:
            tr = simulate(system, event, MP, fixed_step=h)
            err = np.max(np.abs(tr.dw_gfm[0] - ref)) if tr.stable[0] else math.inf
            print(f"   {key:10s} h = {1e3 * h:4.0f} ms:          {tr.stats.n_fev:6d} calls, error {err:.1e}")


@njit(cache=True, fastmath=FASTMATH)
def _lockstep_product(Yr, Yi, Er, Ei, Ir, Ii, sr, si):
    """I[:, w] = Y E[:, w] for the W rows w of E (n, W) at once, rows innermost."""
    n = Er.shape[0]
    for a in range(n):
        sr[:] = 0.0
        si[:] = 0.0
        for b in range(n):
            yr, yi = Yr[a, b], Yi[a, b]
            er, ei = Er[b], Ei[b]
            for w in range(er.shape[0]):
                sr[w] += yr * er[w] - yi * ei[w]
                si[w] += yr * ei[w] + yi * er[w]
        Ir[a, :] = sr
        Ii[a, :] = si


@njit(cache=True, fastmath=FASTMATH)  # the flags of interface.rhs, into which matvec is inlined
def _repeat_matvec(N, Yr, Yi, Er, Ei, Ir, Ii):
    for _ in range(N):
        matvec(Yr, Yi, Er, Ei, Ir, Ii)


@njit(cache=True)
def _repeat_lockstep(N, Yr, Yi, Er, Ei, Ir, Ii, sr, si):
    for _ in range(N):
        _lockstep_product(Yr, Yi, Er, Ei, Ir, Ii, sr, si)


def lockstep(widths: tuple[int, ...], N: int = 20_000) -> None:
    system = get_system("S1")
    Y = system.network_at(None, 0.0)
    Yr, Yi = np.ascontiguousarray(Y.real), np.ascontiguousarray(Y.imag)
    n = Y.shape[0]
    rng = np.random.default_rng(0)
    E = rng.uniform(0.9, 1.1, n) * np.exp(1j * rng.uniform(-1.0, 1.0, n))
    Ir, Ii = np.empty(n), np.empty(n)
    one = best_us(_repeat_matvec, N, Yr, Yi, E.real.copy(), E.imag.copy(), Ir, Ii)
    print(f"2. The network product per row ({n} sources): one row (the engine's) {one:.2f} µs")
    for W in widths:
        Er = np.ascontiguousarray(np.repeat(E.real[:, None], W, axis=1))
        Ei = np.ascontiguousarray(np.repeat(E.imag[:, None], W, axis=1))
        Ir2, Ii2, sr, si = np.empty((n, W)), np.empty((n, W)), np.empty(W), np.empty(W)
        per_row = best_us(_repeat_lockstep, max(1, N // W), Yr, Yi, Er, Ei, Ir2, Ii2, sr, si) / W
        print(f"   {W:2d} rows in lockstep, one matrix: {per_row:.2f} µs a row")


_PIO2_1, _PIO2_2, _PIO2_3 = 1.57079632673412561417e+00, 6.07710050650619224932e-11, 2.02226624879595063154e-21
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
      2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_C = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
      -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)


@njit(cache=True, fastmath={"contract"})
def _sin_cos(x):
    k = math.floor(x * (2.0 / math.pi) + 0.5)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    s = r + r * z * (_S[0] + z * (_S[1] + z * (_S[2] + z * (_S[3] + z * (_S[4] + z * _S[5])))))
    c = 1.0 - 0.5 * z + z * z * (_C[0] + z * (_C[1] + z * (_C[2] + z * (_C[3] + z * (_C[4] + z * _C[5])))))
    odd = k - 2.0 * math.floor(0.5 * k) != 0.0
    upper = k - 4.0 * math.floor(0.25 * k) >= 2.0
    sin_x, cos_x = (c if odd else s), (s if odd else c)
    return (-sin_x if upper else sin_x), (-cos_x if odd != upper else cos_x)


@njit(cache=True, fastmath=FASTMATH)
def _repeat_libm(N, x, Er, Ei):
    for _ in range(N):
        for i in range(x.shape[0]):
            Er[i] = math.cos(x[i])
            Ei[i] = math.sin(x[i])


@njit(cache=True, fastmath=FASTMATH)
def _repeat_polynomial(N, x, Er, Ei):
    for _ in range(N):
        for i in range(x.shape[0]):
            Ei[i], Er[i] = _sin_cos(x[i])


def sines(N: int = 100_000) -> None:
    x = np.random.default_rng(0).uniform(-3.0, 3.0, 51)
    a, b = np.empty(51), np.empty(51)
    libm = best_us(_repeat_libm, N, x, a, b)
    poly = best_us(_repeat_polynomial, N, x, a, b)
    grid = np.random.default_rng(1).uniform(-100.0, 100.0, 100_000)
    c, s = np.empty_like(grid), np.empty_like(grid)
    _repeat_polynomial(1, grid, c, s)
    err = max(np.max(np.abs(c - np.cos(grid))), np.max(np.abs(s - np.sin(grid))))
    print(f"3. 51 sines and cosines: libm {libm:.2f} µs, polynomial {poly:.2f} µs (max error {err:.1e} on |x| < 100)")


@njit(cache=True)
def _repeat_rhs(N, x, Yr, Yi, Yc, mp, sgp, gp, sc, modes, limited, dx, net, work):
    for _ in range(N):
        rhs(x, Yr, Yi, Yc, mp, sgp, gp, sc, modes, limited, dx, net, work)


@njit(cache=True)
def _repeat_error(N, y, K, out):
    err = 0.0
    for _ in range(N):
        error_terms(y, y, K, 0.02, 1e-5, 1e-8, out)
        for q in range(y.shape[0]):  # summed in order, as the engine does
            err += out[q]
    return err


@njit(cache=True)
def _repeat_stage_sums(N, y, K, A, B, out):
    for _ in range(N):
        for m in range(1, 6):
            combine_stages(y, K, A[m], m, 0.02, out)
        combine_stages(y, K, B, 6, 0.02, out)


@njit(cache=True)
def _repeat_modes(N, y, y1, ns, ng, gp, sc, modes):
    moved = False
    for _ in range(N):
        moved |= project(y, ns, ng, sc) | update_modes(y, ns, gp, sc, modes)
        moved |= switch_fraction(y, y1, modes, ns, gp, sc) < 1.0
    return moved


@njit(cache=True)
def _repeat_diverged(N, y, model):
    bad = False
    for _ in range(N):
        bad |= diverged(y, model)
    return bad


@njit(cache=True)
def _repeat_sample(N, y, K, model, net, out, rec):
    ws = workspace(model, y.shape[0])
    weight = np.empty(7)
    for i in range(N):
        n_ranges = dense_ranges(model, ws, False, y.shape[0])
        dense_sample(y, K, 0.02, 0.5, weight, out, ws.ranges, n_ranges)
        record(i % rec.sg.shape[0], out, model, net, ws, False, rec)


def time_budget(N: int = 20_000) -> None:
    system, event = get_system("S1"), reference_events()["pulse"]
    sgp, gp, sc = system.params
    ns, ng = sgp.shape[1], gp.shape[1]
    y = system.x0.copy()
    n = y.shape[0]
    Y = system.network_at(event, 1.0)
    Yr, Yi = np.ascontiguousarray(Y.real), np.ascontiguousarray(Y.imag)
    mp, modes, limited = np.full(ng, MP), np.zeros((N_MODES, ng)), np.zeros(ng, dtype=np.bool_)
    K = np.random.default_rng(0).normal(0.0, 1e-3, (7, n))
    out, dx, net, work = np.empty(n), np.empty(n), np.empty((N_NET, ng)), np.empty((5, ns + ng))
    y1 = y + 1e-4 * K[0]
    model = Model(mp, sgp, gp, sc, Y[None], OMEGA_LIMIT, ANGLE_LIMIT)
    network = Network(Yr, Yi, Y)
    rec = Record(np.empty((1001, ns)), np.empty((1001, ng)), np.empty((4, 1, ng)))
    tr = simulate(system, event, MP)
    steps, calls, samples = tr.stats.n_steps + tr.stats.n_rejected, tr.stats.n_fev, tr.t.shape[0]
    pieces = [  # (what, µs each, how many in the event)
        ("derivative call", best_us(_repeat_rhs, N, y, Yr, Yi, Y, mp, sgp, gp, sc, modes, limited, dx, net,
                                    work), calls),
        ("error estimate and its sum, a step", best_us(_repeat_error, N, y, K, out), steps),
        ("six stage sums, a step", best_us(_repeat_stage_sums, N, y, K, TABLEAU_A, DP_B, out), steps),
        ("limiter modes, a step", best_us(_repeat_modes, N, y, y1, ns, ng, gp, sc, modes), steps),
        ("divergence test, a step", best_us(_repeat_diverged, N, y, model), steps),
        ("output sample", best_us(_repeat_sample, N, y, K, model, network, out, rec), samples),
    ]
    best = best_time(lambda: simulate(system, event, MP), 20)
    total = sum(us * count for _, us, count in pieces) / 1e3
    print(f"4. Where the pulse's time goes ({calls} calls, {steps} steps, {samples} samples):")
    for what, us, count in pieces:
        print(f"   {what:36s} {us:5.2f} µs x {count:5d} = {us * count / 1e3:5.2f} ms")
    print(f"   sum {total:.2f} ms ({1e3 * total / calls:.2f} µs a call) of the event's {1e3 * best:.2f} ms "
          "(best of 20)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--events", nargs="+", default=["pulse", "line_trip"], choices=list(reference_events()))
    parser.add_argument("--steps", nargs="+", type=float, default=[0.01, 0.02, 0.025, 0.03])
    parser.add_argument("--widths", nargs="+", type=int, default=[4, 8, 16])
    args = parser.parse_args()
    fixed_steps(tuple(args.events), tuple(args.steps))
    lockstep(tuple(args.widths))
    sines()
    time_budget()


if __name__ == "__main__":
    main()
