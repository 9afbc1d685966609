"""Score events: simulate, compute the cost terms, normalise by per-scenario references.

The paper normalises "each metric by a scenario-specific reference value drawn from the
baseline simulations". Here the baseline is the same event in the same topology at the
heuristic gain :data:`gfm_env.paper.REFERENCE_MP` the paper compares against, so J there
is Σ w = :data:`gfm_env.paper.J_REFERENCE`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gfm_env.devices import ModelConfig
from gfm_env.grid import Grid, as_grid, is_default
from gfm_env.keys import cache_key
from gfm_env.metrics import TERMS, CostSpec, nan_to, total_cost, trajectory_terms
from gfm_env.observation import OBS_CAP
from gfm_env.paper import REFERENCE_MP
from gfm_env.scenarios import Disturbance, default_disturbance
from gfm_env.simulator import System, Trajectory, get_system, simulate
from gfm_env.system import LRUCache


@dataclass(frozen=True, eq=False)
class EventScore:
    """Cost of B events.

    Attributes:
        J: Total cost per event (B,).
        raw: Raw terms and standard metrics, each (B,).
        normalised: Each term divided by its reference, (B,).
        stable: Stability flag per event (B,).
        trajectory: The simulation behind the score.
    """

    J: np.ndarray
    raw: dict[str, np.ndarray]
    normalised: dict[str, np.ndarray]
    stable: np.ndarray
    trajectory: Trajectory


#: Reference terms kept in memory (:func:`reference_terms`).
REFERENCE_CACHE_SIZE = 256
_REFERENCES: LRUCache[str, dict[str, float]] = LRUCache(REFERENCE_CACHE_SIZE)


def reference_terms(topology: str, config: ModelConfig, disturbance: Disturbance, spec: CostSpec,
                    t_end: float = 10.0, dt_out: float = 0.01, mp_ref: float = REFERENCE_MP,
                    grid: str | Grid | None = None) -> dict[str, float]:
    """Raw terms of the baseline run (mp = ``mp_ref``) of one event in one topology of a grid
    (cached, keyed by :func:`gfm_env.keys.cache_key` on what was simulated and set).

    Raises:
        ValueError: The disturbance is empty, or a reference term is zero (the event does
            not excite that term).
    """
    simulated = {"topology": topology, "model": config, "event": disturbance, "cost": spec, "t_end": t_end,
                 "dt_out": dt_out}
    if not is_default(grid):
        simulated["grid"] = as_grid(grid)
    key = cache_key("reference-terms", simulated=simulated, setting={"kind": "common", "mp": mp_ref}, code=None)
    ref = _REFERENCES.get(key)
    if ref is None:
        ref = _reference_terms(topology, config, disturbance, spec, t_end, dt_out, mp_ref, grid)
        _REFERENCES.put(key, ref)
    return dict(ref)


def _reference_terms(topology: str, config: ModelConfig, disturbance: Disturbance, spec: CostSpec, t_end: float,
                     dt_out: float, mp_ref: float, grid: str | Grid | None) -> dict[str, float]:
    if not disturbance.loads and not disturbance.trips:
        # Without an event the baseline holds its equilibrium to the integration tolerance
        # (at mp_ref = 0.0235, linearly unstable in the default model, round-off grows),
        # so its terms are noise, not a reference.
        raise ValueError(f"disturbance {disturbance.name!r} changes no load and trips no line: it has no "
                         f"reference terms to normalise by")
    traj = simulate(get_system(topology, config, grid), disturbance, mp_ref, t_end=t_end, dt_out=dt_out)
    raw = trajectory_terms(traj, spec)
    ref = {k: float(raw[k][0]) for k in TERMS}
    for k, v in ref.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"reference term {k}={v!r} of {disturbance.name!r} in {topology} is not > 0")
    return ref


def event_references(system: System, events: Sequence[Disturbance], spec: CostSpec, t_end: float = 10.0,
                     dt_out: float = 0.01) -> tuple[list[dict[str, float]], np.ndarray]:
    """Each event's own baseline terms (at :data:`REFERENCE_MP`), in one batched simulation.

    A random event can be one the baseline gain does not survive (a large load change
    with a trip destabilises mp = 0.0235 in some topologies), or one that leaves a term at
    exactly 0; its own terms then cannot normalise anything. Such an event is normalised
    by the topology's scenario references instead (the paper event's terms at the
    baseline gain, :func:`reference_terms`), for all four terms, so J stays one consistent
    weighted sum.

    Returns:
        ``(refs, fallback)``: one dict of reference terms per event, and a (B,) flag of the
        events that fell back to the scenario references.
    """
    events = list(events)
    if not events:
        return [], np.zeros(0, dtype=bool)
    traj = simulate(system, events, REFERENCE_MP, t_end=t_end, dt_out=dt_out)
    raw = trajectory_terms(traj, spec)
    ok = traj.stable.copy()
    for k in TERMS:
        ok &= np.isfinite(raw[k]) & (raw[k] > 0)
    scenario = reference_terms(system.topology, system.config, default_disturbance(), spec, t_end, dt_out,
                               grid=system.grid)
    refs = [{k: float(raw[k][b]) for k in TERMS} if ok[b] else dict(scenario) for b in range(len(events))]
    return refs, ~ok


def score(system: System, disturbance: Disturbance | Sequence[Disturbance] | None, mp: object, *,
          spec: CostSpec | None = None, t_end: float = 10.0, dt_out: float = 0.01,
          refs: Sequence[dict[str, float]] | None = None, **sim_kwargs: object) -> EventScore:
    """Simulate B events and return their costs with per-event references.

    Args:
        system: Topology and model.
        disturbance: One event or one per row (default the paper's load pulse).
        mp: Droop gain(s) as accepted by :func:`gfm_env.simulator.simulate`.
        spec: Cost definition (weights, frequency signal, v_inertia).
        t_end, dt_out: Window and sampling [s].
        refs: Reference terms per event (default: each event's own baseline run at
            :data:`REFERENCE_MP`, see :func:`reference_terms`).
        **sim_kwargs: Passed to :func:`simulate` (tolerances, fixed_step, record).
    """
    spec = spec if spec is not None else CostSpec()
    traj = simulate(system, disturbance, mp, t_end=t_end, dt_out=dt_out, **sim_kwargs)
    raw = trajectory_terms(traj, spec)
    events = traj.disturbances
    if refs is None:
        own = {ev: reference_terms(system.topology, system.config, ev, spec, t_end, dt_out, grid=system.grid)
               for ev in dict.fromkeys(events)}
        refs = [own[ev] for ev in events]
    elif len(refs) != len(events):
        raise ValueError(f"refs must hold one dict per event ({len(events)}), got {len(refs)}")
    ref_rows = {k: np.array([r[k] for r in refs]) for k in TERMS}
    J, normalised = total_cost(raw, ref_rows, spec.weights)
    return EventScore(J=J, raw=raw, normalised=normalised, stable=traj.stable, trajectory=traj)


#: Cap on each normalised term under ``penalty="capped"``: the observation's clip.
TERM_CAP = OBS_CAP


def unstable_cost(weights: dict[str, float]) -> float:
    """J of an unstable event under ``penalty="capped"``: one reference unit per term above
    the worst a stable event can cost, ``(TERM_CAP + 1) x Σw``."""
    return (TERM_CAP + 1.0) * float(sum(weights.values()))


def charged_cost(sc: EventScore, weights: dict[str, float], penalty: str = "capped",
                 unstable_penalty: float = 100.0) -> np.ndarray:
    """The J an env charges for each event of ``sc`` (B,), finite for every row.

    - ``penalty="capped"``: a stable event costs Σ w_k min(term_k/ref_k, TERM_CAP), at
      most ``TERM_CAP x Σw``; an unstable one :func:`unstable_cost`, strictly more. So
      instability never pays, whatever the event's size (the uncapped J of a large random
      event normalised by the paper event's references reaches several hundred).
    - ``penalty="constant"``: the plain J of a stable event, ``unstable_penalty`` otherwise
      (the v0 ids' rule).
    """
    if penalty == "constant":
        return np.where(sc.stable, sc.J, unstable_penalty)
    if penalty != "capped":
        raise ValueError(f"penalty must be 'constant' or 'capped', got {penalty!r}")
    J = sum(weights[k] * np.minimum(nan_to(sc.normalised[k], TERM_CAP), TERM_CAP) for k in TERMS)
    return np.where(sc.stable, J, unstable_cost(weights))
