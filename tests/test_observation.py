"""The observation layout as named parts (gfm_env.observation): every registered id's space is
its parts laid end to end, the optional parts are named, and an unknown field is an error
that lists the known ones."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from gfm_env import ENV_IDS
from gfm_env.config import make_config
from gfm_env.env import layout_of
from gfm_env.observation import OBS_CAP, OPTIONAL_PARTS, PARTS, ObservationLayout, check_part


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_each_id_s_space_is_its_parts_end_to_end(env_id):
    cfg = make_config(**ENV_IDS[env_id])
    layout = layout_of(cfg)
    parts = layout.parts
    assert [p.name for p, _ in parts][:3] == ["action", "J", "terms"]
    assert [sl.start for _, sl in parts] == [0] + [sl.stop for _, sl in parts[:-1]]  # no gap, no overlap
    assert parts[-1][1].stop == layout.size
    env = gym.make(env_id)
    space = env.observation_space
    env.close()
    assert space == layout.space()
    bounds = {"action": (-1.0, 1.0), "J": (0.0, OBS_CAP), "terms": (0.0, OBS_CAP), "progress": (0.0, 1.0),
              "topology": (0.0, 1.0), "area": (0.0, 1.0)}  # the module docstring's table
    sizes = {"action": cfg.n_actions, "J": 1, "terms": 4, "progress": 1, "topology": 4, "area": 5}
    for part, sl in parts:
        assert sl.stop - sl.start == sizes[part.name]
        assert np.all(space.low[sl] == bounds[part.name][0]) and np.all(space.high[sl] == bounds[part.name][1])
    assert {p.name for p, _ in parts} - {"action", "J", "terms"} == {
        name for name in OPTIONAL_PARTS if getattr(cfg, f"observe_{name}")}


def test_a_layout_from_part_names_equals_the_one_from_flags():
    assert ObservationLayout.of(35, ("topology", "area")) == ObservationLayout(35, observe_topology=True,
                                                                                observe_area=True)
    assert ObservationLayout.of() == ObservationLayout()
    layout = ObservationLayout.of(1, ("progress", "topology"))
    assert layout.slice_of("progress") == slice(6, 7) and layout.slice_of("topology") == slice(7, 11)
    assert layout.slice_of("area") is None
    assert [p.name for p in PARTS if p.optional] == list(OPTIONAL_PARTS) == ["progress", "topology", "area"]


@pytest.mark.parametrize("call, match", [
    (lambda: ObservationLayout.of(1, ("clock",)), r"observation field must be one of \['action', 'J', 'terms', "
                                                  r"'progress', 'topology', 'area'\], got 'clock'"),
    (lambda: ObservationLayout.of(1, ("J",)), r"'J' is in every layout; the optional ones are \['progress'"),
    (lambda: ObservationLayout().slice_of("mp"), "observation field must be one of .* got 'mp'"),
    (lambda: ObservationLayout.infer(6, needs=("clock",)), "observation field must be one of .* got 'clock'"),
    (lambda: check_part(""), "got ''"),
])
def test_an_unknown_field_is_named_with_the_known_ones(call, match):
    with pytest.raises(ValueError, match=match):
        call()
