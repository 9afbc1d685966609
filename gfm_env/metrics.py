"""The paper's cost terms (section III) and standard frequency metrics.

All functions take a frequency signal in Hz on a uniform grid, shape (..., n_t), and
reduce the last axis. Terms are returned as dicts of named arrays; :func:`total_cost`
normalises them by per-scenario references and applies the weights of the same names,
so J can be recomputed with other weights from the raw terms.

Definitions (paper eqs. 3-6), Δf = f - f_nom, samples t_i = i Δt, window T = t_N - t_1:

- ``E_avg  = (1/T) Σ_i (v_inertia/2) Δf(t_i)^2``   [Hz²] (v_inertia = 1 by default:
  the paper gives no value; it cancels in the normalised cost for a fixed signal);
- ``R_mean = mean_i |f(t_{i+1}) - f(t_i)| / Δt``   [Hz/s];
- ``R_max  = max_i  |f(t_{i+1}) - f(t_i)| / Δt``   [Hz/s];
- ``F_final = max |Δf|`` over the last 20 % of the window [Hz].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from gfm_env.case68 import F_NOM_HZ
from gfm_env.paper import WEIGHTS as PAPER_WEIGHTS

TERMS = ("E_avg", "R_mean", "R_max", "F_final")
#: Window of the standard windowed RoCoF metric (common in grid codes) [s].
ROCOF_WINDOW_S = 0.5


def _check(f: np.ndarray, dt: float) -> np.ndarray:
    f = np.asarray(f, dtype=float)
    if f.shape[-1] < 3:
        raise ValueError(f"frequency signal needs at least 3 samples, got {f.shape[-1]}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be finite and > 0 s, got {dt!r}")
    return f


def cost_terms(f: np.ndarray, dt: float, *, f_nom: float = F_NOM_HZ, v_inertia: float = 1.0,
               final_fraction: float = 0.2) -> dict[str, np.ndarray]:
    """The four raw terms of the paper's cost.

    Args:
        f: Frequency [Hz], shape (..., n_t), uniform sampling.
        dt: Sampling interval [s].
        f_nom: Nominal frequency [Hz].
        v_inertia: Virtual inertia factor in E_avg [-].
        final_fraction: Share of the window at its end that F_final looks at [-].

    Returns:
        ``E_avg`` [Hz²], ``R_mean`` [Hz/s], ``R_max`` [Hz/s], ``F_final`` [Hz].
    """
    f = _check(f, dt)
    if not 0 < final_fraction <= 1:
        raise ValueError(f"final_fraction must be in (0, 1], got {final_fraction!r}")
    n = f.shape[-1]
    window = (n - 1) * dt
    df = f - f_nom
    rate = np.abs(np.diff(f, axis=-1)) / dt
    start = int(np.floor((1.0 - final_fraction) * (n - 1) + 1e-9))
    return {
        "E_avg": np.sum(0.5 * v_inertia * df**2, axis=-1) / window,
        "R_mean": np.mean(rate, axis=-1),
        "R_max": np.max(rate, axis=-1),
        "F_final": np.max(np.abs(df[..., start:]), axis=-1),
    }


def standard_metrics(f: np.ndarray, dt: float, *, f_nom: float = F_NOM_HZ, rocof_window: float = ROCOF_WINDOW_S,
                     settle_band: float = 0.02) -> dict[str, np.ndarray]:
    """Nadir, peak deviation, windowed RoCoF and settling time.

    Args:
        f: Frequency [Hz], shape (..., n_t).
        dt: Sampling interval [s].
        rocof_window: RoCoF window [s].
        settle_band: Settling band as a fraction of the largest excursion from the final
            value [-].

    Returns:
        ``nadir_hz`` (lowest Δf, negative for an under-frequency), ``t_nadir`` [s],
        ``peak_dev_hz`` (max |Δf|), ``rocof_hz_s`` (max |f(t+w) - f(t)|/w),
        ``settling_time`` [s] (last time |f - f(T)| exceeds the band; 0 if never).
    """
    f = _check(f, dt)
    df = f - f_nom
    k = max(1, int(round(rocof_window / dt)))
    if k >= f.shape[-1]:
        raise ValueError(f"rocof_window={rocof_window} s is longer than the signal")
    dev = np.abs(f - f[..., -1:])
    band = settle_band * np.max(dev, axis=-1, keepdims=True)
    outside = dev > band
    n = f.shape[-1]
    last = n - 1 - np.argmax(outside[..., ::-1], axis=-1)
    settling = np.where(outside.any(axis=-1), (last + 1) * dt, 0.0)
    return {
        "nadir_hz": np.min(df, axis=-1),
        "t_nadir": np.argmin(df, axis=-1) * dt,
        "peak_dev_hz": np.max(np.abs(df), axis=-1),
        "rocof_hz_s": np.max(np.abs(f[..., k:] - f[..., :-k]), axis=-1) / (k * dt),
        "settling_time": np.minimum(settling, (n - 1) * dt),
    }


@dataclass(frozen=True)
class CostSpec:
    """How an event is scored.

    Attributes:
        weights: Weight per term (names of :data:`TERMS`).
        signal: ``"coi"``: the SG centre-of-inertia frequency; ``"gfm"``: each GFM's
            frequency, E_avg and R_mean averaged and R_max, F_final maxed over units.
        v_inertia: Factor in E_avg [-].
        final_fraction: Share of the window F_final looks at [-].
    """

    weights: dict[str, float] = field(default_factory=lambda: dict(PAPER_WEIGHTS))
    signal: Literal["coi", "gfm"] = "coi"
    v_inertia: float = 1.0
    final_fraction: float = 0.2

    def __post_init__(self) -> None:
        if not isinstance(self.weights, dict) or set(self.weights) != set(TERMS):
            raise ValueError(f"weights must have exactly the keys {TERMS}, got "
                             f"{sorted(self.weights) if isinstance(self.weights, dict) else self.weights!r}")
        for k, w in self.weights.items():
            if isinstance(w, bool) or not isinstance(w, (int, float, np.integer, np.floating)) \
                    or not (math.isfinite(w) and w >= 0):
                raise ValueError(f"weights[{k!r}] must be a finite number >= 0, got {w!r}")
        if not any(w > 0 for w in self.weights.values()):
            raise ValueError(f"weights must not all be 0 (J would be 0 for every gain), got {self.weights!r}")
        if self.signal not in ("coi", "gfm"):
            raise ValueError(f"signal must be 'coi' or 'gfm', got {self.signal!r}")
        for name, value, ok, rule in (("v_inertia", self.v_inertia, lambda v: v > 0, "finite and > 0"),
                                      ("final_fraction", self.final_fraction, lambda v: 0 < v <= 1, "in (0, 1]")):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not (math.isfinite(value) and ok(value)):
                raise ValueError(f"{name} must be {rule}, got {value!r}")

    def __hash__(self) -> int:
        return hash((tuple(sorted(self.weights.items())), self.signal, self.v_inertia, self.final_fraction))


def nan_to(x: np.ndarray, value: float = 0.0) -> np.ndarray:
    """``np.nan_to_num(x, nan=value)``; ``x`` itself when all of it is finite (no copy: the
    callers only read it), which is most of an env step's scoring."""
    return x if np.isfinite(x).all() else np.nan_to_num(x, nan=value)


def trajectory_terms(traj: object, spec: CostSpec | None = None) -> dict[str, np.ndarray]:
    """Raw cost terms and standard metrics of every row of a trajectory.

    Unstable rows are scored on the samples before they diverged (the env adds its own
    penalty); check ``traj.stable``.

    Returns:
        Dict of (B,) arrays: the four terms of :data:`TERMS` plus :func:`standard_metrics`.
    """
    spec = spec if spec is not None else CostSpec()
    dt = float(traj.t[1] - traj.t[0])
    f_coi = F_NOM_HZ * (1.0 + nan_to(traj.dw_coi))
    f = f_coi if spec.signal == "coi" else F_NOM_HZ * (1.0 + nan_to(np.moveaxis(traj.dw_gfm, -1, 1)))
    terms = cost_terms(f, dt, v_inertia=spec.v_inertia, final_fraction=spec.final_fraction)
    extra = standard_metrics(f_coi, dt)
    if spec.signal == "gfm":
        terms = {
            "E_avg": terms["E_avg"].mean(axis=1), "R_mean": terms["R_mean"].mean(axis=1),
            "R_max": terms["R_max"].max(axis=1), "F_final": terms["F_final"].max(axis=1),
        }
    return {**terms, **extra}


def total_cost(raw: dict[str, np.ndarray], ref: dict[str, float], weights: dict[str, float] | None = None
               ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """J = Σ_k w_k raw_k / ref_k.

    Args:
        raw: Raw terms (at least the keys of :data:`TERMS`).
        ref: Reference value of each term (a baseline simulation of the same scenario).
        weights: Weights by term name (default the paper's [6, 1, 0.0015, 35]).

    Returns:
        ``(J, normalised)``: the total and each weighted-before normalised term.
    """
    weights = PAPER_WEIGHTS if weights is None else weights
    for k in TERMS:
        r = np.asarray(ref[k], float)
        if not (np.all(np.isfinite(r)) and np.all(r > 0)):
            raise ValueError(f"reference {k}={ref[k]!r} must be finite and > 0")
    normalised = {k: np.asarray(raw[k], float) / ref[k] for k in TERMS}
    J = sum(weights[k] * normalised[k] for k in TERMS)
    return J, normalised
