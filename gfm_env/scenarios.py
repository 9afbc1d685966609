"""Disturbances, topologies and the paper's topology schedules, as plain data.

A :class:`Disturbance` is a tuple of load changes and line trips, each with its own
timing; the simulator turns it into piecewise-constant network configurations. Nothing
here simulates; :class:`gfm_env.simulator.System` validates a disturbance against the
case (unknown bus or branch, islanding, negative load).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from gfm_env.case68 import Case
from gfm_env.grid import Grid, as_grid
from gfm_env.network import is_connected
from gfm_env.paper import N_EVENTS


def check_topology(name: str, grid: str | Grid | None = None) -> str:
    """Return ``name`` if it is a topology of the grid (default the 68-bus), else raise ValueError listing them."""
    return as_grid(grid).check_topology(name)


def topology_schedule(case: int, n_events: int = N_EVENTS, grid: str | Grid | None = None) -> tuple[str, ...]:
    """Topology of each event of Switching case ``case`` (the paper's 1, 2 or 3: switches at events 20/30/40).

    Raises:
        ValueError: Unknown case or non-positive ``n_events``.
    """
    return as_grid(grid).schedule(case, n_events)


@dataclass(frozen=True)
class LoadChange:
    """A change of load at some buses, sustained or as a pulse.

    Attributes:
        size: Amount: a fraction of each bus's own load (``unit="fraction"``) or a total
            in pu on 100 MVA spread over the buses by their load share (``unit="pu"``).
            Negative values shed load.
        buses: Bus numbers; None means every load bus of the case.
        unit: ``"fraction"`` or ``"pu"``.
        power_factor: cos φ of the added load (lagging, 0 < pf <= 1); None keeps each
            bus's own P/Q ratio.
        t_on: Time the change is applied [s] (0 means from t = 0+).
        t_off: Time it is removed [s]; None for a sustained step.
    """

    size: float = 0.1
    buses: tuple[int, ...] | None = None
    unit: Literal["fraction", "pu"] = "fraction"
    power_factor: float | None = None
    t_on: float = 0.0
    t_off: float | None = None

    def __post_init__(self) -> None:
        if not math.isfinite(self.size):
            raise ValueError(f"LoadChange size must be finite, got {self.size!r}")
        if self.unit not in ("fraction", "pu"):
            raise ValueError(f"LoadChange unit must be 'fraction' or 'pu', got {self.unit!r}")
        if self.power_factor is not None and not (0.0 < self.power_factor <= 1.0):
            raise ValueError(f"LoadChange power_factor must be in (0, 1], got {self.power_factor!r}")
        if not (math.isfinite(self.t_on) and self.t_on >= 0.0):
            raise ValueError(f"LoadChange t_on must be finite and >= 0 s, got {self.t_on!r}")
        if self.t_off is not None and not (math.isfinite(self.t_off) and self.t_off > self.t_on):
            raise ValueError(f"LoadChange t_off must be > t_on={self.t_on} s, got {self.t_off!r}")
        if self.buses is not None:
            object.__setattr__(self, "buses", tuple(int(b) for b in self.buses))
            if len(self.buses) == 0:
                raise ValueError("LoadChange buses must be None (all load buses) or non-empty")

    def active(self, t: float) -> bool:
        return self.t_on <= t and (self.t_off is None or t < self.t_off)

    def delta_pq(self, case: Case) -> tuple[np.ndarray, np.ndarray]:
        """Change of P and Q load per bus [pu], arrays of shape (n_bus,).

        Raises:
            ValueError: Unknown bus, a bus without load in ``"fraction"`` mode, or a
                resulting negative load.
        """
        buses = case.load_buses if self.buses is None else self.buses
        rows = np.array([case.check_bus(b, "LoadChange buses") for b in buses])
        p0, q0 = case.p_load[rows], case.q_load[rows]
        if self.unit == "fraction":
            empty = [int(b) for b, p in zip(buses, p0) if p == 0]
            if empty:
                raise ValueError(f"LoadChange buses {empty} have no load, so a fraction of it changes nothing; "
                                 f"use unit='pu' or buses among the load buses {case.load_buses}")
            dp = self.size * p0
        else:
            share = np.abs(p0) / np.sum(np.abs(p0)) if np.sum(np.abs(p0)) > 0 else np.full(len(rows), 1 / len(rows))
            dp = self.size * share
        if self.power_factor is None:
            ratio = np.divide(q0, p0, out=np.zeros_like(p0), where=p0 != 0)
            dq = dp * ratio
        else:
            dq = dp * math.tan(math.acos(self.power_factor))
        if np.any(p0 + dp < 0):
            bad = [int(b) for b, ok in zip(buses, p0 + dp >= 0) if not ok]
            raise ValueError(f"LoadChange size={self.size} makes the load negative at buses {bad}")
        DP, DQ = np.zeros(case.n_bus), np.zeros(case.n_bus)
        np.add.at(DP, rows, dp)
        np.add.at(DQ, rows, dq)
        return DP, DQ


@dataclass(frozen=True)
class LineTrip:
    """A branch opened at time ``t``.

    Attributes:
        branch: ``"from-to"`` as in the case tables (either orientation), e.g. ``"26-28"``;
            a second circuit between the same buses ``"from-to#2"``.
        t: Trip time [s].
    """

    branch: str
    t: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.branch, str):
            raise TypeError(f"LineTrip branch must be a str 'from-to' as in the case tables, e.g. '26-28', got "
                            f"{self.branch!r} ({type(self.branch).__name__})")
        ends, _, circuit = self.branch.partition("#")
        parts = ends.split("-")
        if len(parts) != 2 or not all(p.strip().isdigit() for p in parts) or (circuit and not circuit.isdigit()):
            raise ValueError(f"LineTrip branch must be written 'from-to' with two bus numbers, e.g. '26-28' (a "
                             f"second circuit '26-28#2'), got {self.branch!r}")
        if isinstance(self.t, bool) or not isinstance(self.t, (int, float)):
            raise TypeError(f"LineTrip t must be a real number [s], got {self.t!r} ({type(self.t).__name__})")
        if not (math.isfinite(self.t) and self.t >= 0.0):
            raise ValueError(f"LineTrip t must be finite and >= 0 s, got {self.t!r}")


@dataclass(frozen=True)
class Disturbance:
    """One event: any number of load changes and line trips.

    Attributes:
        loads: Load changes.
        trips: Line trips.
        name: Label for tables and figures.
    """

    loads: tuple[LoadChange, ...] = ()
    trips: tuple[LineTrip, ...] = ()
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "loads", tuple(self.loads))
        object.__setattr__(self, "trips", tuple(self.trips))
        for item in self.loads:
            if not isinstance(item, LoadChange):
                raise ValueError(f"Disturbance loads must hold LoadChange items, got {item!r}")
        for item in self.trips:
            if not isinstance(item, LineTrip):
                raise ValueError(f"Disturbance trips must hold LineTrip items, got {item!r}")

    def breakpoints(self) -> tuple[float, ...]:
        """Times (> 0) at which the network changes [s]."""
        times = {ld.t_on for ld in self.loads} | {ld.t_off for ld in self.loads if ld.t_off is not None}
        times |= {tr.t for tr in self.trips}
        return tuple(sorted(t for t in times if t > 0.0))


def load_pulse(size: float = 0.1, t_off: float = 5.0, buses: tuple[int, ...] | None = None) -> Disturbance:
    """The paper's "completed load change": +size of load at t = 0+, removed at ``t_off``.

    DESIGN.md section 2 explains why a pulse (not a sustained step) is the reading of
    "one ESC iteration = a completed load change" that gives an interior optimum.
    """
    return Disturbance(loads=(LoadChange(size=size, buses=buses, t_off=t_off),),
                       name=f"load pulse {size:+.0%} 0-{t_off:g} s")


def default_disturbance() -> Disturbance:
    """The repeatable paper event: +10 % of every load bus's load from 0+ to 5 s."""
    return load_pulse()


def fig5_disturbance(branch: str | None = None, size: float = 0.3, grid: str | Grid | None = None) -> Disturbance:
    """Paper Fig. 5: a line trip (default the grid's first line out in S2: 26-28 on the
    68-bus) and a large load change at the same instant (sustained)."""
    branch = as_grid(grid).fig5_branch() if branch is None else branch
    return Disturbance(loads=(LoadChange(size=size),), trips=(LineTrip(branch),),
                       name=f"trip {branch} + load {size:+.0%}")


@dataclass(frozen=True)
class DisturbanceSampler:
    """Seeded random events: a load pulse at a few buses, sometimes with a line trip.

    Attributes:
        size_range: Range of the load change as a fraction of the chosen buses' load.
        n_buses_range: Inclusive range of the number of load buses that change (the top
            capped at the buses there are: 35 on the 68-bus).
        trip_probability: Chance that a line trip accompanies the load change.
        pulse_probability: Chance the load change is a pulse (else sustained).
        t_off: Removal time of a pulse [s].
        trippable: The lines a trip may take; empty: the grid's catalogue
            (:attr:`gfm_env.grid.Grid.trippable`: every line whose loss alone keeps the
            network in one piece). Checked against the grid by :meth:`check`.
    """

    size_range: tuple[float, float] = (0.05, 0.2)
    n_buses_range: tuple[int, int] = (1, 35)
    trip_probability: float = 0.3
    pulse_probability: float = 1.0
    t_off: float = 5.0
    trippable: tuple[str, ...] = field(default=(), repr=False)

    def __post_init__(self) -> None:
        lo, hi = self.size_range
        if not (math.isfinite(lo) and math.isfinite(hi) and -1.0 < lo <= hi):
            raise ValueError(f"size_range must be finite with -1 < low <= high, got {self.size_range!r}")
        n_lo, n_hi = self.n_buses_range
        if not (1 <= n_lo <= n_hi):
            raise ValueError(f"n_buses_range must satisfy 1 <= low <= high, got {self.n_buses_range!r}")
        for name in ("trip_probability", "pulse_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)!r}")
        if not (math.isfinite(self.t_off) and self.t_off > 0):
            raise ValueError(f"t_off must be a finite removal time > 0 s, got {self.t_off!r}")
        object.__setattr__(self, "trippable", tuple(self.trippable))

    def lines(self, grid: str | Grid | None = None) -> tuple[str, ...]:
        """The lines a trip may take on ``grid``: :attr:`trippable`, or the grid's catalogue."""
        return self.trippable or as_grid(grid).trippable

    def check(self, grid: str | Grid | None = None) -> DisturbanceSampler:
        """Raise ValueError unless the sampler fits ``grid``: its lines are branches whose loss
        alone keeps the network in one piece, its fewest buses no more than there are."""
        g = as_grid(grid)
        for branch in self.trippable:
            try:
                k = g.case.branch_index(branch)
            except ValueError as err:
                raise ValueError(f"trippable: {err}") from None
            if not is_connected(g.case, [k]):
                raise ValueError(f"trippable: tripping {branch!r} alone islands the S1 network of grid {g.name}")
        if self.n_buses_range[0] > g.n_gfm:
            raise ValueError(f"n_buses_range: grid {g.name} has {g.n_gfm} load buses, fewer than the low end "
                             f"{self.n_buses_range[0]}")
        return self

    def sample(self, rng: np.random.Generator, topology: str = "S1", area: str | None = None,
               grid: str | Grid | None = None) -> Disturbance:
        """Draw one event using only ``rng``; trips never island ``topology``.

        With ``area`` (one of the grid's areas) the load change hits only that area's
        load buses (at most as many as it has) and a trip only one of its own lines; an area
        without a trippable line gets the load change alone. Without it the draws are
        exactly those of the unconfined sampler.
        """
        g = as_grid(grid)
        case = g.case
        pool = g.gfm_buses if area is None else g.gfm_buses_of(area)
        n_hi = min(self.n_buses_range[1], len(pool))
        n = int(rng.integers(min(self.n_buses_range[0], n_hi), n_hi + 1))
        buses = tuple(sorted(int(b) for b in rng.choice(pool, size=n, replace=False)))
        size = float(rng.uniform(*self.size_range))
        t_off = self.t_off if rng.random() < self.pulse_probability else None
        loads = (LoadChange(size=size, buses=buses, t_off=t_off),)
        trips: tuple[LineTrip, ...] = ()
        if rng.random() < self.trip_probability:
            out = [case.branch_index(b) for b in g.topologies[g.check_topology(topology)]]
            lines = self.lines(g)
            if area is not None:
                lines = tuple(b for b in lines if b in g.branches_within(area))
            ok = [b for b in lines
                  if case.branch_index(b) not in out and is_connected(case, out + [case.branch_index(b)])]
            if ok:
                trips = (LineTrip(ok[int(rng.integers(len(ok)))]),)
        where = "" if area is None else f" in {area}"
        name = f"load {size:+.1%} at {n} buses{where}" + (f" + trip {trips[0].branch}" if trips else "")
        return Disturbance(loads=loads, trips=trips, name=name)

