"""The tracked tuned constant against training events it never saw (slow: about 35,000 simulations).

The v3 headline once measured every tuner against a constant fitted on 600 events: noise,
beaten by 0.0093 pu by 27 per episode on further training events. This check would have
caught it: on a fresh block of training episodes, no gain near the tracked constant beats
it with confidence (a paired comparison per episode, Bonferroni over the gains tried),
while the old 600-event fit is beaten there.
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
#: The constant v3 was first published with: fitted on the first 600 training events.
OLD_FIT = 0.007419852050373601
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
    gains = np.array([mp + k * STEP for k in range(-3, 4)])
    beaten = beaten_on_fresh_events(gains, _per_episode(table, lanes, gains), mp)
    assert not beaten, f"the tracked constant {mp:.5f} is beaten on fresh events by {beaten}"
    old = np.array([OLD_FIT + k * STEP for k in range(-3, 4)])
    assert beaten_on_fresh_events(old, _per_episode(table, lanes, old), OLD_FIT), \
        "the check has no teeth: the old 600-event fit is not beaten on the fresh block"
