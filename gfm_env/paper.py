"""The paper's constants, in one place (Kwon, Yu, Mukherjee & Salsbury, PNNL).

Every other module refers to these by name; a number from the paper appears nowhere else.

- :data:`REFERENCE_MP`: the heuristic droop gain the paper compares against (Fig. 5) and
  the gain our normalisation baseline runs at [pu].
- :data:`MP_RANGE`: the gain range of the paper's sweep and of the ESC (Fig. 3) [pu].
- :data:`WEIGHTS`: the cost weights [w1, w2, w3, w4] of section III, by term name.
- :data:`TOPOLOGIES`: the branches out of service in S1-S4.
- :data:`CASES`: the topology schedules of cases 1-3 (Fig. 4).
- :data:`N_EVENTS`: the ESC horizon of every case [events].
- :data:`OPTIMA`, :data:`COST_LEVELS`, :data:`ESC_BANDS`: the numbers the paper reports,
  for the reproduction report and the figures.
- :data:`WEIGHT_SENSITIVITY`: the "absolute sensitivities" the paper reports for its weights.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Final

#: The paper's heuristic base gain, the baseline of the normalisation [pu].
REFERENCE_MP: Final = 0.0235

#: Droop gain range of the sweep and the ESC [pu].
MP_RANGE: Final = (0.003, 0.022)

#: Cost weights of section III: E_avg, R_mean, R_max, F_final.
WEIGHTS: Final = MappingProxyType({"E_avg": 6.0, "R_mean": 1.0, "R_max": 0.0015, "F_final": 35.0})

#: J of the baseline gain on its own event: every normalised term is 1 [-].
J_REFERENCE: Final = sum(WEIGHTS.values())

#: Topologies: branches out of service before the event.
TOPOLOGIES: Final = MappingProxyType({
    "S1": (),
    "S2": ("26-28",),
    "S3": ("26-28", "41-42"),
    "S4": ("25-26",),
})

#: Switching cases: (event index where the topology changes, new topology).
CASES: Final = MappingProxyType({
    1: ((0, "S1"), (30, "S2")),
    2: ((0, "S1"), (30, "S4")),
    3: ((0, "S1"), (20, "S2"), (40, "S3")),
})

#: ESC iterations per case [events].
N_EVENTS: Final = 60

#: Cost-optimal gain the paper reads off Fig. 3, per topology [pu].
OPTIMA: Final = MappingProxyType({"S1": 0.011, "S2": 0.012, "S3": 0.015, "S4": 0.014})

#: Cost level at the bottom of each Fig. 3 curve, as the paper states it [-].
COST_LEVELS: Final = MappingProxyType({"S1": "10-12", "S2": "13-17", "S3": "13-17", "S4": "13-17"})

#: Bands the relay ESC oscillates in after settling (Fig. 4): (case, topology) -> text [pu].
ESC_BANDS: Final = MappingProxyType({(1, "S1"): "0.010-0.012", (1, "S2"): "0.012-0.014", (2, "S4"): "0.0125-0.015"})

#: The well-damped gain of Fig. 5 [pu].
FIG5_DAMPED_MP: Final = 0.0125

#: Fig. 5 as judged here: the line 26-28 trip with this load step (fraction of every
#: load, sustained), run for ``FIG5_T_END`` s, the oscillation read over the last 5 s [-, s].
FIG5_LOAD: Final = 0.2
FIG5_T_END: Final = 20.0
FIG5_LATE: Final = 15.0

#: "The corresponding sensitivity analysis yields absolute sensitivities of [0.31, 0.76,
#: 0.27, 0.76]" (section III), per weight in :data:`WEIGHTS`' order; the paper does not
#: define the quantity (``gfm_env.experiments.weights`` tries the candidates).
WEIGHT_SENSITIVITY: Final = MappingProxyType({"E_avg": 0.31, "R_mean": 0.76, "R_max": 0.27, "F_final": 0.76})
