"""Network: Y-bus with branch outages, Newton power flow, reduction to source nodes.

The branch model is the PST/MATPOWER one with the off-nominal tap at the from bus:
``Y_ff = (y + jb/2)/tap**2``, ``Y_ft = Y_tf = -y/tap``, ``Y_tt = y + jb/2``.

With sources behind impedances and constant-admittance loads the network is linear, so
it is Kron-reduced once per configuration to the internal source nodes:
``I_src = Y_red @ E_src``. Each derivative call is then one small dense product.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from gfm_env.case68 import PQ, PV, SLACK, Case


class PowerFlowError(RuntimeError):
    """The Newton power flow did not converge."""


F = TypeVar("F", bound=Callable)


@functools.cache
def _blas_threads():
    """The process's thread pools, found once (about 0.2 ms)."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def on_one_blas_thread(fn: F) -> F:
    """Run ``fn`` with BLAS on one thread. A threaded BLAS splits a product or a solve, and
    so its sums, by its thread count: the power flow and the reduced matrices, and every
    trajectory after them, would change in round-off with ``OPENBLAS_NUM_THREADS`` (and a
    current-limited event by a few hundred derivative calls). Entering and leaving the limit
    costs about 0.04 ms a call, against 0.33 ms for a reduction, which two threads do not
    make faster. The limit is the process's: Python threads running these at the same
    time can restore each other's setting out of order."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with _blas_threads().limit(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper


def build_ybus(case: Case, out: Iterable[int] = ()) -> np.ndarray:
    """Dense bus admittance matrix (no loads) with the branches in ``out`` removed.

    Args:
        case: The case (its bus shunts included).
        out: Branch rows (see :meth:`Case.branch_index`) that are out of service.

    Returns:
        Complex array (n_bus, n_bus) [pu].
    """
    on = np.ones(len(case.f_bus), dtype=bool)
    on[list(out)] = False
    f = np.array([case.bus_index[n] for n in case.f_bus[on]])
    t = np.array([case.bus_index[n] for n in case.t_bus[on]])
    y = 1.0 / (case.r[on] + 1j * case.x[on])
    bc = 0.5j * case.b[on]
    tap = case.tap[on]
    Y = np.zeros((case.n_bus, case.n_bus), dtype=complex)
    np.add.at(Y, (f, f), (y + bc) / tap**2)
    np.add.at(Y, (t, t), y + bc)
    np.add.at(Y, (f, t), -y / tap)
    np.add.at(Y, (t, f), -y / tap)
    if case.gs is not None or case.bs is not None:  # bus shunts (the 68-bus tables have none)
        zero = np.zeros(case.n_bus)
        Y[np.diag_indices(case.n_bus)] += (zero if case.gs is None else case.gs) + 1j * (
            zero if case.bs is None else case.bs)
    return Y


def is_connected(case: Case, out: Iterable[int]) -> bool:
    """True if the network without the branches in ``out`` is one island."""
    on = np.ones(len(case.f_bus), dtype=bool)
    on[list(out)] = False
    f = [case.bus_index[n] for n in case.f_bus[on]]
    t = [case.bus_index[n] for n in case.t_bus[on]]
    graph = coo_matrix((np.ones(len(f)), (f, t)), shape=(case.n_bus, case.n_bus))
    n_islands, _ = connected_components(graph, directed=False)
    return n_islands == 1


@dataclass(frozen=True, eq=False)
class PowerFlow:
    """A solved power flow.

    Attributes:
        V: Complex bus voltages [pu].
        S_inj: Net complex injection per bus (generation minus load) [pu].
        iterations: Newton iterations used.
        mismatch: Final max |ΔS| [pu].
    """

    V: np.ndarray
    S_inj: np.ndarray
    iterations: int
    mismatch: float


@on_one_blas_thread
def newton_power_flow(
    Y: np.ndarray,
    bus_type: np.ndarray,
    v_set: np.ndarray,
    p_spec: np.ndarray,
    q_spec: np.ndarray,
    tol: float = 1e-10,
    max_iter: int = 30,
) -> PowerFlow:
    """Full AC Newton-Raphson power flow in polar coordinates.

    Args:
        Y: Bus admittance matrix [pu].
        bus_type: 1 slack, 2 PV, 3 PQ per bus.
        v_set: Voltage magnitude of slack and PV buses (flat start elsewhere) [pu].
        p_spec, q_spec: Specified net injection per bus [pu] (q_spec used at PQ buses).
        tol: Convergence tolerance on the largest power mismatch [pu].
        max_iter: Iteration cap.

    Raises:
        PowerFlowError: Not converged within ``max_iter`` iterations (or diverged).
    """
    n = len(bus_type)
    pv_pq = np.flatnonzero(bus_type != SLACK)
    pq = np.flatnonzero(bus_type == PQ)
    Vm = np.where((bus_type == PV) | (bus_type == SLACK), v_set, 1.0).astype(float)
    Va = np.zeros(n)
    s_spec = p_spec + 1j * q_spec
    for it in range(max_iter + 1):
        V = Vm * np.exp(1j * Va)
        S = V * np.conj(Y @ V)
        dS = S - s_spec
        F = np.concatenate([dS.real[pv_pq], dS.imag[pq]])
        mismatch = float(np.max(np.abs(F)))
        if not np.isfinite(mismatch):
            break
        if mismatch < tol:
            return PowerFlow(V=V, S_inj=S, iterations=it, mismatch=mismatch)
        # dS/dVa and dS/dVm (MATPOWER's dSbus_dV, dense).
        Ibus = Y @ V
        dS_dVa = 1j * np.diag(V) @ np.conj(np.diag(Ibus) - Y * V[None, :])
        dS_dVm = np.diag(V) @ np.conj(Y * (V / Vm)[None, :]) + np.diag(np.conj(Ibus) * V / Vm)
        J = np.block(
            [
                [dS_dVa.real[np.ix_(pv_pq, pv_pq)], dS_dVm.real[np.ix_(pv_pq, pq)]],
                [dS_dVa.imag[np.ix_(pq, pv_pq)], dS_dVm.imag[np.ix_(pq, pq)]],
            ]
        )
        dx = np.linalg.solve(J, -F)
        Va[pv_pq] += dx[: len(pv_pq)]
        Vm[pq] += dx[len(pv_pq) :]
    raise PowerFlowError(
        f"Newton power flow did not converge in {max_iter} iterations "
        f"(last mismatch {mismatch:.3e} pu, tolerance {tol:.1e} pu)"
    )


@on_one_blas_thread
def kron_reduce(Y_aug: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eliminate every node not in ``keep`` from an augmented admittance matrix.

    Args:
        Y_aug: Admittance matrix of buses plus internal source nodes [pu].
        keep: Indices of the nodes kept (the internal source nodes).

    Returns:
        ``(Y_red, K)``: ``I_keep = Y_red @ E_keep`` and the eliminated node voltages
        ``V_elim = K @ E_keep``.
    """
    elim = np.setdiff1d(np.arange(len(Y_aug)), keep)
    Y_kk = Y_aug[np.ix_(keep, keep)]
    Y_ke = Y_aug[np.ix_(keep, elim)]
    Y_ek = Y_aug[np.ix_(elim, keep)]
    Y_ee = Y_aug[np.ix_(elim, elim)]
    K = -np.linalg.solve(Y_ee, Y_ek)
    return Y_kk + Y_ke @ K, K
