"""The model the solver integrates: one bundle of a row's arrays, and the hooks it calls.

The solver (:mod:`gfm_env.solver`) is an adaptive Dormand-Prince integrator over
piecewise-constant segments; it knows states, steps and samples, not generators or
inverters. Everything it needs from the 68-bus model comes through this module, in the
manner of TOPS' solvers, which know nothing about power systems:

- :class:`Model`, one row's parameters as a single argument (a ``NamedTuple``, which numba
  passes whole and caches): droop gains, packed device parameters, the segments' reduced
  admittance matrices and the divergence thresholds. :class:`Batch` holds them for B rows,
  and :func:`row` takes one out.
- :class:`Workspace`, the discrete state the solver holds over a step (the limiter modes,
  the current-limit set and its trial at the step's end) and the model's scratch arrays.
- :class:`Record`, the output arrays of the samples.
- the hooks, each a compiled function of (state, model, network, workspace):

  ==================== ==============================================================
  :func:`workspace`    the discrete state and scratch of a row
  :func:`error_size`   how many states the error norm counts
  :func:`network`      one segment's network, from the model's matrices
  :func:`start`        the discrete state at the initial state
  :func:`network_changed` the discrete state after a segment's network replaces the last
  :func:`derivative`   dx/dt with the discrete state held (:func:`gfm_env.interface.rhs`)
  :func:`step_switches` whether the held set differs at the step's end (the step is halved)
  :func:`switch_fraction` where in the step a limiter mode switches (linear estimate)
  :func:`accept`       project and update the discrete state after an accepted step
  :func:`diverged`     whether the row has lost synchronism
  :func:`dense_ranges` the state ranges a sample needs interpolated
  :func:`record`       write sample k; :func:`fill_undefined` the samples after a failure
  ==================== ==============================================================

A different device model is a module with these hooks; the solver imports them by name.
(numba caches no function that takes another compiled function as an argument, nor a
closure over one, so the hooks are bound at import, not passed.)
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from gfm_env.devices import DELTA, FASTMATH, N_MODES, N_SG_ROWS, OMEGA_STATES, PMT, SG_M, gfm_index, gfm_omega
from gfm_env.interface import N_NET, over_limit_after_rhs, rhs, update_limit_set
from gfm_env.modes import project, update_modes
from gfm_env.modes import switch_fraction as _mode_switch_fraction

#: A row is declared unstable when any SG speed deviation exceeds this [pu] ...
OMEGA_LIMIT = 0.05
#: ... or any source angle leaves the SG centre-of-inertia angle by more than this [rad].
ANGLE_LIMIT = 2.0 * np.pi
#: Rows of a record's ``net`` array: GFM P, Q, |Vt| and in-current-limit, per sample.
N_RECORD_NET = 4


class Model(NamedTuple):
    """One row's model.

    Attributes:
        mp: P-f droop gain of each GFM (ng,) [pu].
        sgp: SG parameters (``ClassicalGenerator.pack``, rows ``SG_ROWS``).
        gp: GFM per-unit parameters (``REGFMA1.pack``, rows ``GFM_ROWS``).
        sc: GFM scalar parameters (``SCALARS``).
        Ys: The reduced admittance matrices of the segments (n_unique, n_src, n_src).
        omega_limit: Divergence threshold on SG speed deviations [pu].
        angle_limit: Divergence threshold on source angles from the SG centre of inertia [rad].
    """

    mp: np.ndarray
    sgp: np.ndarray
    gp: np.ndarray
    sc: np.ndarray
    Ys: np.ndarray
    omega_limit: float
    angle_limit: float


class Batch(NamedTuple):
    """B rows' models: ``mp`` (B, ng) and ``sc`` (B, n_sc) per row, the rest shared (:class:`Model`)."""

    mp: np.ndarray
    sgp: np.ndarray
    gp: np.ndarray
    sc: np.ndarray
    Ys: np.ndarray
    omega_limit: float
    angle_limit: float


class Network(NamedTuple):
    """One segment's reduced admittance: real part, imaginary part, complex (n_src, n_src)."""

    Yr: np.ndarray
    Yi: np.ndarray
    Yc: np.ndarray


class Workspace(NamedTuple):
    """The discrete state held over a step, and scratch.

    Attributes:
        modes: Limiter modes (N_MODES, ng), held over each step.
        limited: Current-limit set (ng,), held over each step.
        trial: The current-limit set at the step's end, taken if the step is accepted.
        net: Terminal quantities of the last derivative call (N_NET, ng).
        work: Source voltages and currents of the last derivative call (5, n_src).
        dx: A derivative for a full record's sample.
        ranges: State ranges (start, stop) a sample interpolates (:func:`dense_ranges`).
    """

    modes: np.ndarray
    limited: np.ndarray
    trial: np.ndarray
    net: np.ndarray
    work: np.ndarray
    dx: np.ndarray
    ranges: np.ndarray


class Record(NamedTuple):
    """Sample outputs: SG speed deviations (n_t, ns), GFM frequency deviations (n_t, ng) and,
    for a full record, GFM P, Q, |Vt| and limited (N_RECORD_NET, n_t, ng); B rows of each in a batch."""

    sg: np.ndarray
    gfm: np.ndarray
    net: np.ndarray


@njit(cache=True, inline="always")
def row(batch: Batch, b: int) -> Model:
    """Row ``b``'s model."""
    return Model(batch.mp[b], batch.sgp, batch.gp, batch.sc[b], batch.Ys, batch.omega_limit, batch.angle_limit)


@njit(cache=True, inline="always")
def record_row(rec: Record, b: int) -> Record:
    """Row ``b``'s outputs."""
    return Record(rec.sg[b], rec.gfm[b], rec.net[b])


@njit(cache=True)
def workspace(model: Model, n: int) -> Workspace:
    """A row's discrete state (no mode set, no unit limited) and scratch, for n states."""
    ns = model.sgp.shape[1]
    ng = model.gp.shape[1]
    return Workspace(np.zeros((N_MODES, ng)), np.zeros(ng, dtype=np.bool_), np.zeros(ng, dtype=np.bool_),
                     np.empty((N_NET, ng)), np.empty((5, ns + ng)), np.empty(n),
                     np.zeros((1 + len(OMEGA_STATES), 2), dtype=np.int64))


@njit(cache=True, inline="always")
def error_size(model: Model, n: int) -> int:
    """The states the error norm averages over: without a P-measurement delay the last GFM
    block (xpm) is constant and left out, so such a model steps exactly as before the block
    existed. With detailed machines (their states follow the GFM blocks) every state counts."""
    return n if model.sc[PMT] > 0.0 or model.sgp.shape[0] > N_SG_ROWS else n - model.gp.shape[1]


@njit(cache=True, inline="always")
def network(model: Model, i: int) -> Network:
    """Network ``i`` of the model's matrices."""
    Yc = model.Ys[i]
    return Network(np.ascontiguousarray(Yc.real), np.ascontiguousarray(Yc.imag), Yc)


@njit(cache=True, inline="always")
def start(y: np.ndarray, model: Model, ws: Workspace) -> None:
    """The limiter modes at the initial state."""
    update_modes(y, model.sgp.shape[1], model.gp, model.sc, ws.modes)


@njit(cache=True, inline="always")
def network_changed(y: np.ndarray, model: Model, net: Network, ws: Workspace) -> bool:
    """The current-limit set at ``y`` under a new network; True if it changed."""
    return update_limit_set(y, net.Yr, net.Yi, net.Yc, model.sgp, model.gp, model.sc, ws.modes, ws.limited, ws.work)


@njit(cache=True, inline="always")
def derivative(y: np.ndarray, model: Model, net: Network, ws: Workspace, out: np.ndarray) -> None:
    """dx/dt at ``y`` into ``out``, the limiter modes and current-limit set held."""
    rhs(y, net.Yr, net.Yi, net.Yc, model.mp, model.sgp, model.gp, model.sc, ws.modes, ws.limited, out, ws.net,
        ws.work)


@njit(cache=True, inline="always")
def step_switches(ynew: np.ndarray, model: Model, net: Network, ws: Workspace) -> bool:
    """Whether the current-limit set at the step's end ``ynew`` differs from the held one
    (called after :func:`derivative` at ``ynew``); the set found is kept in ``ws.trial``."""
    ws.trial[:] = ws.limited
    if ws.limited.any() or over_limit_after_rhs(ws.work, model.sgp.shape[1], model.gp):
        return update_limit_set(ynew, net.Yr, net.Yi, net.Yc, model.sgp, model.gp, model.sc, ws.modes, ws.trial,
                                ws.work)
    return False  # the derivative at ynew showed the set stays empty


@njit(cache=True, inline="always")
def switch_fraction(y: np.ndarray, ynew: np.ndarray, model: Model, ws: Workspace) -> float:
    """Fraction of the step y -> ynew at which the first limiter mode switches (2.0: none)."""
    return _mode_switch_fraction(y, ynew, ws.modes, model.sgp.shape[1], model.gp, model.sc)


@njit(cache=True, inline="always")
def accept(y: np.ndarray, model: Model, net: Network, ws: Workspace, switched: bool) -> bool:
    """After an accepted step to ``y``: integrators back on their bounds, the limiter modes
    and the current-limit set updated. True if the derivative at ``y`` must be evaluated
    again (the state, the modes or the set changed)."""
    ns = model.sgp.shape[1]
    moved = project(y, ns, model.gp.shape[1], model.sc) | update_modes(y, ns, model.gp, model.sc, ws.modes)
    if moved:  # the sources' EMFs may have changed: the set is found again
        update_limit_set(y, net.Yr, net.Yi, net.Yc, model.sgp, model.gp, model.sc, ws.modes, ws.limited, ws.work)
    else:  # same state and modes as the end-of-step check
        ws.limited[:] = ws.trial
    return moved or switched


@njit(cache=True)
def diverged_state(y: np.ndarray, ns: int, ng: int, sgp: np.ndarray, omega_limit: float, angle_limit: float) -> bool:
    """Whether state ``y`` has lost synchronism: a non-finite state, an SG speed deviation
    over ``omega_limit`` or a source angle more than ``angle_limit`` from the SG
    centre-of-inertia angle."""
    msum = 0.0
    dcoi = 0.0
    for i in range(ns):
        if not (math.isfinite(y[i]) and math.isfinite(y[ns + i])):
            return True
        if abs(y[ns + i]) > omega_limit:
            return True
        dcoi += sgp[SG_M, i] * y[i]
        msum += sgp[SG_M, i]
    dcoi /= msum
    for i in range(ns):
        if abs(y[i] - dcoi) > angle_limit:
            return True
    for j in range(ng):
        if abs(y[gfm_index(DELTA, j, ns, ng)] - dcoi) > angle_limit:
            return True
    return not _finite(y, gfm_index(0, 0, ns, ng))


@njit(cache=True, inline="always")
def diverged(y: np.ndarray, model: Model) -> bool:
    """:func:`diverged_state` under the model's thresholds."""
    return diverged_state(y, model.sgp.shape[1], model.gp.shape[1], model.sgp, model.omega_limit, model.angle_limit)


@njit(cache=True, fastmath=FASTMATH)
def _finite(y: np.ndarray, lo: int) -> bool:
    """True if ``y[lo:]`` is all finite: their sum times 0 (without 'nnan'/'ninf', a NaN or an
    infinity survives the multiplication), a reduction that vectorises."""
    acc = 0.0
    for k in range(lo, y.shape[0]):
        acc += y[k] * 0.0
    return acc == 0.0


@njit(cache=True, inline="always")
def dense_ranges(model: Model, ws: Workspace, full: bool, n: int) -> int:
    """Fill ``ws.ranges`` with the state ranges a sample needs; returns their count.

    A full record needs every state. A frequency record needs the SG speeds and the GFM
    blocks the frequencies are read from under the held limiter modes (``OMEGA_STATES``):
    a block whose mode no unit is in is not read.
    """
    ranges = ws.ranges
    if full:
        ranges[0, 0], ranges[0, 1] = 0, n
        return 1
    ns = model.sgp.shape[1]
    ng = model.gp.shape[1]
    ranges[0, 0], ranges[0, 1] = ns, 2 * ns
    count = 1
    for block, mode in OMEGA_STATES:
        if mode < 0 or _any_set(ws.modes[mode]):
            ranges[count, 0], ranges[count, 1] = gfm_index(block, 0, ns, ng), gfm_index(block + 1, 0, ns, ng)
            count += 1
    return count


@njit(cache=True)
def _any_set(mode: np.ndarray) -> bool:
    """True if any unit is in this limiter mode (a row of ``modes``)."""
    for j in range(mode.shape[0]):
        if mode[j] > 0.0:
            return True
    return False


@njit(cache=True, inline="always")
def record(k: int, y: np.ndarray, model: Model, net: Network, ws: Workspace, full: bool, rec: Record) -> None:
    """Write sample ``k`` of state ``y``: SG speeds, GFM frequencies and, for a full record, the
    terminal quantities of the derivative at ``y``."""
    ns = model.sgp.shape[1]
    ng = model.gp.shape[1]
    o_sg, o_g, mp, gp, sc, modes = rec.sg, rec.gfm, model.mp, model.gp, model.sc, ws.modes  # fields read once
    for i in range(ns):
        o_sg[k, i] = y[ns + i]
    for j in range(ng):
        o_g[k, j] = gfm_omega(y, j, ns, ng, mp, gp, sc, modes)
    if full:
        derivative(y, model, net, ws, ws.dx)
        o_net, values = rec.net, ws.net
        for r in range(o_net.shape[0]):
            for j in range(ng):
                o_net[r, k, j] = values[r, j]


@njit(cache=True)
def fill_undefined(k: int, rec: Record, full: bool) -> None:
    """Samples from ``k`` on are undefined after a row stops."""
    rec.sg[k:] = np.nan
    rec.gfm[k:] = np.nan
    if full:
        rec.net[:, k:] = np.nan


@njit(cache=True)
def diverged_rows(X: np.ndarray, ng: int, sgp: np.ndarray, omega_limit: float, angle_limit: float) -> np.ndarray:
    """Rows of a batch of states (B, n_states) that have lost synchronism (the solver's test)."""
    out = np.zeros(X.shape[0], dtype=np.bool_)
    for b in range(X.shape[0]):
        out[b] = diverged_state(X[b], sgp.shape[1], ng, sgp, omega_limit, angle_limit)
    return out
