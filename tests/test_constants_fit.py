"""The tracked tuned constant against training events it never saw (slow: about 17,000 simulations).

The v3 headline once measured every tuner against a constant fitted on 600 events, whose
bootstrap half-width is ±0.0017 pu. This is the check item 6 of issue 30 asks for: on a fresh
block of 40 training episodes, no gain within three grid steps of the tracked constant beats
it with confidence (a paired comparison per episode, Bonferroni over the gains tried). The
check has teeth: a gain two steps above it, standing in as the fit, is beaten there.

What the block does not show: the old 600-event fit (0.00742) is 2.1 ± 11.9 worse per
episode than the tracked constant here, too little to tell apart. Training events are flat
below the optimum (their many trips want low gains) and steep above it; the old fit's
harm shows on the evaluation lists (+50 per episode, docs/constant_refit.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gfm_env.config import make_config
from gfm_env.env import event_plan
from gfm_env.experiments.fits import beaten_on_fresh_events
from gfm_env.experiments.oracle import GRID_POINTS, CostTable
from gfm_env.experiments.protocol import BASELINE, TRAIN_ID, scenario_config
from gfm_env.experiments.rollouts import env_kwargs
from gfm_env.paper import MP_RANGE
from gfm_env.results import read_frame

TRACKED = Path(__file__).resolve().parents[1] / "benchmarks" / "v3"
#: Training lanes no step of the benchmark uses (fits 0-199, searches and their check 0-79, lists 1000-1029,
#: SB3's evaluation 10,000+, validation 20,000+).
FRESH = range(500_000, 500_040)
#: Grid steps tried on each side of the tracked constant.
FIT_STEPS = 3
STEP = (MP_RANGE[1] - MP_RANGE[0]) / (GRID_POINTS - 1)


def _per_episode(table: CostTable, lanes: list, gains: np.ndarray) -> np.ndarray:
    J = table.cost((e, mp) for plan in lanes for e in plan for mp in gains)
    return J.reshape(len(lanes), -1, len(gains)).sum(axis=1)


@pytest.mark.slow
def test_no_gain_beats_the_tracked_constant_on_fresh_training_events():
    constants = read_frame(TRACKED / "constants.csv").set_index("name")
    mp = float(constants.loc[BASELINE, "mp"])
    train_cfg = make_config(**{**env_kwargs(TRAIN_ID), "n_events": 60})
    lanes = [event_plan(train_cfg, seed) for seed in FRESH]
    table = CostTable(scenario_config("random", 60))
    gains = np.array([mp + k * STEP for k in range(-FIT_STEPS, FIT_STEPS + 1)])
    per_episode = _per_episode(table, lanes, gains)
    beaten = beaten_on_fresh_events(gains, per_episode, mp)
    assert not beaten, f"the tracked constant {mp:.5f} is beaten on fresh events by {beaten}"
    above = gains[FIT_STEPS + 2]  # two grid steps above: beaten when the check has power
    assert beaten_on_fresh_events(gains, per_episode, above), \
        f"the check has no teeth: {above:.5f}, two grid steps above the constant, is not beaten on the fresh block"
