"""The five areas of the 68-bus system, and which load bus (and so which GFM) lies in each.

The 68-bus system is the reduced model of the New England Test System (NETS, G1-G9) and
the New York Power System (NYPS, G10-G13) with three equivalent neighbouring areas
(G14, G15, G16). The generators' areas are the data's ``gen.csv`` column ``area`` (its
README: "G1-G9 New England (NETS), G10-G13 New York (NYPS), G14, G15, G16 = equivalents of
the three neighbouring areas"), as in Singh & Pal, *IEEE PES Task Force on Benchmark
Systems for Stability Controls: Report on the 68-Bus, 16-Machine, 5-Area System* (2013),
and Canizares et al., *Benchmark Models for the Analysis and Control of Small-Signal
Oscillatory Dynamics in Power Systems*, IEEE Trans. Power Syst. 32(1), 2017.

Buses: each bus belongs to the area of the generator it is nearest to along the network,
measured by the summed series reactance of the path (:func:`bus_areas`). This reproduces
the partition's tie lines: NETS-NYPS 60-61, 53-54 and 27-53, the ties the Task-Force
report names (tested); the equivalents' areas are the buses on their radial connections
(AREA3: 40, 41 with G14; AREA4: 42 with G15; AREA5: 18, 50, 51 with G16). Load buses per
area: NETS 17, NYPS 12, AREA3 2, AREA4 1, AREA5 3 (35 in all).
"""

from __future__ import annotations

import functools
import heapq

import numpy as np

from gfm_env.case68 import _col, _read, load_case68

#: Area names, in the order of zonal actions and of the area one-hot.
AREAS: tuple[str, ...] = ("NETS", "NYPS", "AREA3", "AREA4", "AREA5")


def check_area(name: str) -> str:
    """Return ``name`` if it is an area, else raise ValueError listing them."""
    if name not in AREAS:
        raise ValueError(f"area must be one of {list(AREAS)}, got {name!r}")
    return name


@functools.cache
def bus_areas() -> dict[int, str]:
    """Area of every bus: that of the generator nearest by summed series reactance."""
    case = load_case68()
    gen_area = _col(_read("gen.csv"), "area", int)
    adj: dict[int, list[tuple[int, float]]] = {int(b): [] for b in case.bus}
    for f, t, x in zip(case.f_bus, case.t_bus, case.x):
        adj[int(f)].append((int(t), abs(float(x))))
        adj[int(t)].append((int(f), abs(float(x))))
    owner: dict[int, str] = {}
    heap = [(0.0, int(bus), AREAS[area - 1]) for bus, area in zip(case.gen_bus, gen_area)]
    heapq.heapify(heap)
    while heap:
        d, bus, area = heapq.heappop(heap)
        if bus in owner:
            continue
        owner[bus] = area
        for nxt, x in adj[bus]:
            if nxt not in owner:
                heapq.heappush(heap, (d + x, nxt, area))
    return owner


@functools.cache
def load_buses_of(area: str) -> tuple[int, ...]:
    """The load buses (GFM buses) of ``area``, ascending."""
    check_area(area)
    return tuple(b for b in load_case68().load_buses if bus_areas()[b] == area)


@functools.cache
def gfm_area_index() -> np.ndarray:
    """Area index (into :data:`AREAS`) of each of the 35 GFMs, in load-bus order."""
    areas = bus_areas()
    return np.array([AREAS.index(areas[b]) for b in load_case68().load_buses], dtype=np.int64)


def tie_lines() -> tuple[str, ...]:
    """Branches whose ends lie in different areas, as ``"from-to"``."""
    case, areas = load_case68(), bus_areas()
    return tuple(bid for bid, f, t in zip(case.branch_ids, case.f_bus, case.t_bus) if areas[int(f)] != areas[int(t)])


def branches_within(area: str) -> tuple[str, ...]:
    """Branches with both ends in ``area``."""
    check_area(area)
    case, areas = load_case68(), bus_areas()
    return tuple(bid for bid, f, t in zip(case.branch_ids, case.f_bus, case.t_bus)
                 if areas[int(f)] == area and areas[int(t)] == area)
