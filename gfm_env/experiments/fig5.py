"""The paper's Fig. 5 event: a line trip with a large load step, judged by how the GFM
frequencies oscillate at its end.

The event (trip 26-28 with a sustained +20 % load step) is run for
:data:`~gfm_env.paper.FIG5_T_END` s; what counts is the peak-to-peak GFM frequency over the
last seconds, from :data:`~gfm_env.paper.FIG5_LATE` s on. The calibration
(:mod:`gfm_env.experiments.calibrate`) and the reproduction (:mod:`gfm_env.experiments.reproduce`)
read it the same way.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gfm_env.case68 import F_NOM_HZ
from gfm_env.paper import FIG5_LATE, FIG5_LOAD, FIG5_T_END
from gfm_env.scenarios import fig5_disturbance
from gfm_env.simulator import System, Trajectory, simulate

#: What counts as reproducing Fig. 5, on :func:`fig5_response`'s peak-to-peak [Hz]: at
#: most the first at the damped gain (0.0125), at least the second at 0.0235.
FIG5_DAMPED_PP_HZ, FIG5_OSCILLATING_PP_HZ = 1e-3, 0.3


def fig5_response(system: System, gains: Sequence[float] | np.ndarray) -> tuple[Trajectory, np.ndarray]:
    """The paper's Fig. 5 event (trip 26-28 with a sustained +20 % load step) at each gain,
    over :data:`~gfm_env.paper.FIG5_T_END` s, and the peak-to-peak GFM frequency over
    :data:`~gfm_env.paper.FIG5_LATE` s to the end [Hz] (B,): the largest over the 35 GFMs,
    NaN for a diverged run."""
    traj = simulate(system, fig5_disturbance(size=FIG5_LOAD, grid=system.grid), np.asarray(gains, float),
                    t_end=FIG5_T_END)
    late = F_NOM_HZ * traj.dw_gfm[:, traj.t >= FIG5_LATE - 1e-9]
    pp = (late.max(axis=1) - late.min(axis=1)).max(axis=1)
    return traj, np.where(traj.stable, pp, np.nan)
