"""The solver: each row integrated on its own, compiled, rows in parallel.

An adaptive Dormand-Prince 5(4) with 4th-order dense output (the interpolant of SciPy's
``RK45``) integrates one row over piecewise-constant segments. It knows states, steps and
samples, not devices: the model enters as one argument (:class:`gfm_env.model.Model`) and
through the hooks of :mod:`gfm_env.model` (the derivative, the discrete state held over a
step, the divergence test, the samples). The discrete state (the 68-bus model's limiter
modes and current-limit set) is held over each step so the right-hand side is smooth
inside it. A switch inside a step is located by shortening the step to the hook's
estimate (:func:`gfm_env.model.switch_fraction`); a step at whose end the held set would
differ (:func:`gfm_env.model.step_switches`) is halved until the change lies within
``H_EVENT``. Rows run in parallel (numba ``prange``), so a batch row equals its single run
exactly and a diverging row (:func:`gfm_env.model.diverged`) never touches another.

Threading layer: numba's default on Linux is GNU OpenMP, which kills a process forked
after it started its threads ("fork() called from a process already using GNU OpenMP").
Gymnasium's ``AsyncVectorEnv`` forks by default, so the package asks numba for a
*fork-safe* layer (TBB if a compatible one is installed, else numba's own workqueue,
about 7 % slower here) unless ``NUMBA_THREADING_LAYER`` is set. The workqueue layer is
not safe against two threads launching kernels at once; :func:`integrate_batch` holds
the GIL for its whole run (no ``nogil``), so Python threads take turns.

The engine's pieces are public (the tableau ``TABLEAU_A`` with ``gfm_env.integrate.DP_B``,
``DP_E``, ``DP_P``; :func:`combine_stages`, :func:`error_terms`, :func:`dense_sample`, and
the model's hooks), so the measurements of what bounds it
(``scripts/engine_bounds.py``, ``scripts/integrator_experiment.py``) time the engine's
own code, not a copy of it.

Compiled functions are cached on disk (``cache=True``, in ``__pycache__`` next to the
modules), so only the first call on a machine pays the compile. Every process runs the
engine as loaded from that cache (:func:`ensure_compiled`): the machine code numba builds
in the process that compiles differs in round-off from the one it loads from the cache.
"""

from __future__ import annotations

import logging
import math
import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
from numba import njit, prange

if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "forksafe"

from gfm_env.integrate import DP_B, DP_E, DP_P  # noqa: E402
from gfm_env.model import (  # noqa: E402
    Batch,
    Model,
    Record,
    accept,
    dense_ranges,
    derivative,
    diverged,
    error_size,
    fill_undefined,
    network,
    network_changed,
    record,
    record_row,
    row,
    start,
    step_switches,
    switch_fraction,
    workspace,
)

TABLEAU_A = np.zeros((6, 6))
TABLEAU_A[1, :1] = [1 / 5]
TABLEAU_A[2, :2] = [3 / 40, 9 / 40]
TABLEAU_A[3, :3] = [44 / 45, -56 / 15, 32 / 9]
TABLEAU_A[4, :4] = [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]
TABLEAU_A[5, :5] = [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]

#: Steps are shortened to land within this of a limiter switch [s].
H_EVENT = 1e-4
#: Step attempts per event before the row is stopped as hung.
MAX_TRIES = 2_000_000


logger = logging.getLogger(__name__)
#: Set in the subprocess that compiles the engine for :func:`ensure_compiled`.
_COMPILING = "GFM_ENV_COMPILING"
_cached = False


def ensure_compiled() -> None:
    """Have the engine (:func:`integrate_batch`) compiled into numba's on-disk cache before
    this process first runs it, so that it runs the cached machine code.

    The process that compiles a cached function links its callees as fresh LLVM code and
    optimises them together; every later process links them from the cache. The two
    builds differ in round-off on current-limited events (by about 1e-13 pu, and by some
    derivative calls), so the first process on a machine would get other numbers than
    every process after it. When the cache has no engine, a subprocess compiles it (about
    30 s, once per machine) and this process then loads it like any other. Where the cache
    cannot be written, this process compiles the engine itself, as does every process there.
    """
    global _cached
    if _cached or os.environ.get(_COMPILING):
        return
    _cached = True
    if _engine_cached():
        return
    logger.info("compiling the simulation engine into numba's cache (once per machine, about 30 s)")
    code = ("from gfm_env.scenarios import default_disturbance; from gfm_env.simulator import get_system, simulate; "
            "simulate(get_system('S1'), default_disturbance(), 0.011, t_end=0.1)")
    try:
        subprocess.run([sys.executable, "-c", code], env={**os.environ, _COMPILING: "1"}, check=True,
                       capture_output=True, timeout=900)
    except (OSError, subprocess.SubprocessError) as exc:
        logger.warning("compiling the engine in a subprocess failed (%s); compiling it in this process", exc)


def _engine_cached() -> bool:
    """Whether numba's cache holds the engine built for this process's target (numba keys
    each entry on the CPU name and features, so ``NUMBA_CPU_NAME=generic`` has its own)."""
    cache = getattr(integrate_batch, "_cache", None)
    files = getattr(cache, "_cache_file", None)
    if files is None:  # caching is off or numba's internals moved: nothing to load, compile here
        return True
    try:
        magic = integrate_batch.targetctx.codegen().magic_tuple()
        return any(key[1] == magic for key in files._load_index())
    except Exception:  # numba's private layout changed: fall back on the index file alone
        return Path(files._index_path).exists()


@njit(cache=True)
def error_terms(y: np.ndarray, ynew: np.ndarray, K: np.ndarray, h: float, rtol: float, atol: float,
                 out: np.ndarray) -> None:
    """Each state's squared scaled error estimate, ``(h Σ_j E_j K_j / (atol + rtol max(|y|,
    |ynew|)))**2``, in one pass over the states (so the loop vectorises); each state's sum
    is taken in the order j."""
    e = DP_E
    for q in range(out.shape[0]):
        slope = (e[0] * K[0, q] + e[1] * K[1, q] + e[2] * K[2, q] + e[3] * K[3, q] + e[4] * K[4, q]
                 + e[5] * K[5, q] + e[6] * K[6, q])
        out[q] = (h * slope / (atol + rtol * max(abs(y[q]), abs(ynew[q])))) ** 2


@njit(cache=True)
def combine_stages(y: np.ndarray, K: np.ndarray, w: np.ndarray, m: int, h: float, out: np.ndarray) -> None:
    """``out = y + h Σ_{j<m} w_j K_j``: a stage's state (m = 1 ... 5), or the step's end (m = 6).

    Written out for each m, so the loop over states vectorises (a loop over j inside it
    would not) and each state's sum is still taken in the order j.
    """
    n = out.shape[0]
    if m == 1:
        for q in range(n):
            out[q] = y[q] + h * (w[0] * K[0, q])
    elif m == 2:
        for q in range(n):
            out[q] = y[q] + h * (w[0] * K[0, q] + w[1] * K[1, q])
    elif m == 3:
        for q in range(n):
            out[q] = y[q] + h * (w[0] * K[0, q] + w[1] * K[1, q] + w[2] * K[2, q])
    elif m == 4:
        for q in range(n):
            out[q] = y[q] + h * (w[0] * K[0, q] + w[1] * K[1, q] + w[2] * K[2, q] + w[3] * K[3, q])
    elif m == 5:
        for q in range(n):
            out[q] = y[q] + h * (w[0] * K[0, q] + w[1] * K[1, q] + w[2] * K[2, q] + w[3] * K[3, q] + w[4] * K[4, q])
    else:
        for q in range(n):
            out[q] = y[q] + h * (w[0] * K[0, q] + w[1] * K[1, q] + w[2] * K[2, q] + w[3] * K[3, q] + w[4] * K[4, q]
                                 + w[5] * K[5, q])


@njit(cache=True)
def _dense(y: np.ndarray, K: np.ndarray, h: float, theta: float, weight: np.ndarray, out: np.ndarray, lo: int,
           hi: int) -> None:
    """States ``lo:hi`` at t + θh from the step's 4th-order interpolant (``weight``: its
    polynomials at θ, from :func:`dense_sample`), written out over the 7 stages so the
    loop over states vectorises."""
    w0, w1, w2, w3, w4, w5, w6 = weight[0], weight[1], weight[2], weight[3], weight[4], weight[5], weight[6]
    for q in range(lo, hi):
        out[q] = y[q] + h * (K[0, q] * theta * w0 + K[1, q] * theta * w1 + K[2, q] * theta * w2
                             + K[3, q] * theta * w3 + K[4, q] * theta * w4 + K[5, q] * theta * w5
                             + K[6, q] * theta * w6)


@njit(cache=True)
def dense_sample(y: np.ndarray, K: np.ndarray, h: float, theta: float, weight: np.ndarray, out: np.ndarray,
                 ranges: np.ndarray, n_ranges: int) -> None:
    """The states in ``ranges[:n_ranges]`` (rows of start, stop) at t + θh: the ones a sample
    needs (:func:`gfm_env.model.dense_ranges`)."""
    for j in range(7):
        weight[j] = DP_P[j, 0] + theta * (DP_P[j, 1] + theta * (DP_P[j, 2] + theta * DP_P[j, 3]))
    for r in range(n_ranges):
        _dense(y, K, h, theta, weight, out, ranges[r, 0], ranges[r, 1])


@njit(cache=True)
def integrate_row(x0: np.ndarray, seg_idx: np.ndarray, seg_end: np.ndarray, n_seg: int, t_out: np.ndarray,
                  rtol: float, atol: float, fixed_step: float, full: bool, model: Model, rec: Record,
                  counters: np.ndarray) -> float:
    """Integrate one row over its segments; returns the failure time (inf if stable).

    Args:
        x0: Initial state (n,).
        seg_idx: Segment s sees the model's network ``seg_idx[s]`` (:func:`gfm_env.model.network`).
        seg_end: End time of each segment [s].
        n_seg: Number of segments used (the arrays may be padded).
        t_out: Sample times [s].
        fixed_step: > 0 for fixed steps, else adaptive.
        full: Record everything the model records, not only its frequencies.
        model: The row's model (:class:`gfm_env.model.Model`).
        rec: Its outputs (:class:`gfm_env.model.Record`).
        counters: (steps, rejected, fev) accumulated.
    """
    n = x0.shape[0]
    n_t = t_out.shape[0]
    y = x0.copy()
    K = np.empty((7, n))
    ytmp = np.empty(n)
    ynew = np.empty(n)
    weight = np.empty(7)
    scratch = np.empty(n)
    ws = workspace(model, n)
    start(y, model, ws)
    tries = 0
    t = 0.0
    h = fixed_step if fixed_step > 0 else 1e-3
    h_min = 1e-7
    n_err = error_size(model, n)
    k_out = 0
    t_fail = np.inf
    for s in range(n_seg):
        net = network(model, seg_idx[s])
        t_end = seg_end[s]
        network_changed(y, model, net, ws)
        # A sample at a breakpoint shows the network after the change (right-continuous),
        # with the discrete state of that network.
        if k_out == 0 and t_out[0] == t:
            k_out = 1
        if k_out > 0 and abs(t_out[k_out - 1] - t) <= 1e-12 * max(1.0, t):
            record(k_out - 1, y, model, net, ws, full, rec)
        derivative(y, model, net, ws, K[0])
        counters[2] += 1
        while t < t_end - 1e-12 * max(1.0, t_end):
            tries += 1
            if tries > MAX_TRIES:  # a hang guard; never reached in the tested configurations
                h = -1.0
                break
            h = min(h, t_end - t)
            for st in range(1, 6):
                combine_stages(y, K, TABLEAU_A[st], st, h, ytmp)
                derivative(ytmp, model, net, ws, K[st])
            combine_stages(y, K, DP_B, 6, h, ynew)
            derivative(ynew, model, net, ws, K[6])
            counters[2] += 6
            err = 0.0
            if fixed_step <= 0:
                error_terms(y, ynew, K, h, rtol, atol, scratch)
                for q in range(n):  # summed in order
                    err += scratch[q]
                err = math.sqrt(err / n_err)
                if not math.isfinite(err):
                    err = 1e10
                if err > 1.0 and h > h_min:
                    counters[1] += 1
                    h = max(h_min, h * max(0.2, 0.9 * err ** -0.2))
                    continue
            # The held discrete set at the step's end (kept for the next step if it is accepted).
            switches = step_switches(ynew, model, net, ws)
            if h > H_EVENT:
                # A mode switches inside the step: redo the step up to just past the
                # switch (linear estimate of the switching time).
                theta = switch_fraction(y, ynew, model, ws)
                h_switch = max(H_EVENT, theta * h + 0.5 * H_EVENT)
                if switches:
                    h_switch = min(h_switch, max(H_EVENT, 0.5 * h))  # halve until the change is located
                if h_switch < h:
                    h = h_switch
                    continue
            # A step forced through at h_min (a switching instant) is kept; divergence is
            # judged by the state alone.
            if diverged(ynew, model):
                fill_undefined(k_out, rec, full)
                return t + h
            if k_out < n_t and t_out[k_out] <= t + h + 1e-12:  # the step's samples, under its held modes
                n_ranges = dense_ranges(model, ws, full, n)
                while k_out < n_t and t_out[k_out] <= t + h + 1e-12:
                    dense_sample(y, K, h, (t_out[k_out] - t) / h, weight, ytmp, ws.ranges, n_ranges)
                    record(k_out, ytmp, model, net, ws, full, rec)
                    k_out += 1
            t += h
            for q in range(n):
                y[q] = ynew[q]
                K[0, q] = K[6, q]
            counters[0] += 1
            if accept(y, model, net, ws, switches):
                derivative(y, model, net, ws, K[0])
                counters[2] += 1
            if fixed_step > 0:
                h = fixed_step
            else:
                h = h * (10.0 if err == 0.0 else min(10.0, 0.9 * err ** -0.2))
        if h < 0.0:
            t_fail = t
            fill_undefined(k_out, rec, full)
            return t_fail
        t = t_end
    return t_fail


@njit(cache=True, parallel=True)
def integrate_batch(x0: np.ndarray, seg_idx: np.ndarray, seg_end: np.ndarray, n_seg: np.ndarray, t_out: np.ndarray,
                    rtol: float, atol: float, fixed_step: float, full: bool, batch: Batch, rec: Record,
                    counters: np.ndarray, t_fail: np.ndarray) -> None:
    """Integrate B rows in parallel: row b starts from ``x0[b]`` with model
    ``row(batch, b)`` and writes ``record_row(rec, b)``, ``counters[b]`` and ``t_fail[b]``.

    Rows are dealt to the threads alternately (prange splits its range into contiguous
    blocks), so a batch sorted by cost, such as a gain sweep, still loads every core. A
    single row runs in the calling thread: starting the parallel loop costs about 0.3 ms.
    """
    B = x0.shape[0]
    if B == 1:
        t_fail[0] = integrate_row(x0[0], seg_idx[0], seg_end[0], n_seg[0], t_out, rtol, atol, fixed_step, full,
                                  row(batch, 0), record_row(rec, 0), counters[0])
        return
    order = np.concatenate((np.arange(0, B, 2), np.arange(1, B, 2)))
    for k in prange(B):
        b = order[k]
        t_fail[b] = integrate_row(x0[b], seg_idx[b], seg_end[b], n_seg[b], t_out, rtol, atol, fixed_step, full,
                                  row(batch, b), record_row(rec, b), counters[b])
