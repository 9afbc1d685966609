"""An independent reference integration: SciPy's ``solve_ivp`` on the same right-hand side.

The solver (:mod:`gfm_env.solver`) holds the limiter modes over a step, locates mode
switches and projects integrators onto their bounds. This reference does none of that:
it integrates the non-smooth vector field itself (every evaluation takes the limiter
modes its own state implies, :meth:`gfm_env.system.System.derivatives`) with SciPy's
DOP853 (or Radau) at tight tolerances, segment by segment between the event's network
changes. Agreement between the two checks the solver's integrator, step control and
switch handling against code it shares nothing with but the equations.

It is slow (one Python call per derivative); the tests, ``scripts/make_reference.py``
and :mod:`gfm_env.experiments.bench_sim` use it on a few events.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from gfm_env.scenarios import Disturbance
from gfm_env.system import System


def reference_simulation(system: System, event: Disturbance, mp: float, t_end: float = 10.0, dt_out: float = 0.01,
                         rtol: float = 1e-10, atol: float = 1e-12, method: str = "DOP853") -> dict[str, np.ndarray]:
    """One event integrated by ``solve_ivp``, sampled like :func:`gfm_env.simulator.simulate`.

    Args:
        system: Topology and model.
        event: The disturbance.
        mp: Droop gain of every GFM [pu].
        t_end, dt_out: Window and sampling [s].
        rtol, atol: ``solve_ivp`` tolerances.
        method: ``"DOP853"`` or ``"Radau"``.

    Returns:
        ``t`` (n_t,) [s], ``dw_sg`` (n_t, 16), ``dw_gfm`` (n_t, 35), ``dw_coi`` (n_t,) [pu],
        and ``n_fev`` (derivative calls).
    """
    system.validate(event)
    n_t = int(round(t_end / dt_out)) + 1
    t_out = np.linspace(0.0, (n_t - 1) * dt_out, n_t)
    gains = np.full((1, system.n_gfm), float(mp))
    ends = sorted({b for b in event.breakpoints() if b < t_end} | {t_end})
    x, t0, n_fev = system.x0.copy(), 0.0, 0
    X = np.empty((n_t, system.n_states))
    for t1 in ends:
        Y = system.network_at(event, 0.5 * (t0 + t1))
        sample = (t_out >= t0) & ((t_out < t1) if t1 < t_end else (t_out <= t1))

        def f(t: float, y: np.ndarray, Y: np.ndarray = Y) -> np.ndarray:
            return system.derivatives(y[None], Y, gains)[0]

        t_eval = t_out[sample]
        ends_here = len(t_eval) > 0 and t_eval[-1] == t1
        sol = solve_ivp(f, (t0, t1), x, method=method, t_eval=t_eval if ends_here else np.append(t_eval, t1),
                        rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed on {event.name!r} at t={sol.t[-1]:.4f} s: {sol.message}")
        X[sample] = sol.y[:, :len(t_eval)].T
        x = sol.y[:, -1]  # the state at t1 starts the next segment
        n_fev += sol.nfev
        t0 = t1
    xs, _ = system.split(X)
    M = system.sg.M
    dw_sg = xs[:, 1]
    return {"t": t_out, "dw_sg": dw_sg, "dw_gfm": system.gfm_omega(X, gains), "dw_coi": dw_sg @ M / M.sum(),
            "n_fev": np.int64(n_fev)}


def reference_events() -> dict[str, Disturbance]:
    """The four events the engine is held to (S1, mp = 0.011): a sustained load step, a
    line trip, the paper's load pulse, and a large local pulse that drives GFMs into Pmax
    and Imax (units at buses 20 and 21 pass P = 1.0 and two reach the current limit)."""
    from gfm_env.paper import TOPOLOGIES
    from gfm_env.scenarios import LineTrip, LoadChange, default_disturbance

    return {
        "load_step": Disturbance(loads=(LoadChange(0.05),), name="load step +5 %"),
        "line_trip": Disturbance(trips=(LineTrip(TOPOLOGIES["S2"][0], t=0.5),), name="trip 26-28 at 0.5 s"),
        "pulse": default_disturbance(),
        "pmax_imax": Disturbance(loads=(LoadChange(3.0, buses=(20, 21), t_off=5.0),),
                                 name="load pulse +300 % at buses 20, 21"),
    }
