"""The areas of a grid, and which load bus (and so which GFM) lies in each (default: the 68-bus's five).

Thin views of :class:`gfm_env.grid.Grid` (its ``areas``, ``bus_area`` and helpers), each
taking the grid (a name or a Grid; default the 68-bus of the tables). On the 68-bus:

The 68-bus system is the reduced model of the New England Test System (NETS, G1-G9) and
the New York Power System (NYPS, G10-G13) with three equivalent neighbouring areas
(G14, G15, G16). The generators' areas are the data's ``gen.csv`` column ``area`` (its
README: "G1-G9 New England (NETS), G10-G13 New York (NYPS), G14, G15, G16 = equivalents of
the three neighbouring areas"), as in Singh & Pal, *IEEE PES Task Force on Benchmark
Systems for Stability Controls: Report on the 68-Bus, 16-Machine, 5-Area System* (2013),
and Canizares et al., *Benchmark Models for the Analysis and Control of Small-Signal
Oscillatory Dynamics in Power Systems*, IEEE Trans. Power Syst. 32(1), 2017.

Buses: each bus belongs to the area of the generator it is nearest to along the network,
measured by the summed series reactance of the path (:func:`gfm_env.grid.nearest_generator_areas`). This reproduces
the partition's tie lines: NETS-NYPS 60-61, 53-54 and 27-53, the ties the Task-Force
report names (tested); the equivalents' areas are the buses on their radial connections
(AREA3: 40, 41 with G14; AREA4: 42 with G15; AREA5: 18, 50, 51 with G16). Load buses per
area: NETS 17, NYPS 12, AREA3 2, AREA4 1, AREA5 3 (35 in all).
"""

from __future__ import annotations

import numpy as np

from gfm_env.grid import Grid, as_grid

#: The 68-bus's area names, in the order of zonal actions and of the area one-hot (the
#: default grid's :attr:`gfm_env.grid.Grid.areas`; another grid has its own).
AREAS: tuple[str, ...] = ("NETS", "NYPS", "AREA3", "AREA4", "AREA5")


def check_area(name: str, grid: str | Grid | None = None) -> str:
    """Return ``name`` if it is an area of the grid, else raise ValueError listing them."""
    return as_grid(grid).check_area(name)


def bus_areas(grid: str | Grid | None = None) -> dict[int, str]:
    """Area of every bus (the 68-bus: that of the generator nearest by summed series reactance)."""
    return as_grid(grid).bus_area


def load_buses_of(area: str, grid: str | Grid | None = None) -> tuple[int, ...]:
    """The load buses (GFM buses) of ``area``, ascending."""
    return as_grid(grid).gfm_buses_of(area)


def gfm_area_index(grid: str | Grid | None = None) -> np.ndarray:
    """Area index (into the grid's areas) of each GFM, in site order."""
    return as_grid(grid).gfm_area_index


def tie_lines(grid: str | Grid | None = None) -> tuple[str, ...]:
    """Branches whose ends lie in different areas, as ``"from-to"``."""
    return as_grid(grid).tie_lines()


def branches_within(area: str, grid: str | Grid | None = None) -> tuple[str, ...]:
    """Branches with both ends in ``area``."""
    return as_grid(grid).branches_within(area)
