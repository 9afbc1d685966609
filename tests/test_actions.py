"""Action kinds as types: each owns its space, its map and the inverse, and a new one is a class
and a registration line; per-row REGFM_A1 scalars in the simulator."""

from dataclasses import dataclass
from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest

import gfm_env  # noqa: F401
from gfm_env.actions import (
    ACTION_KINDS,
    ActionKind,
    CommonGain,
    PerGFMGains,
    Settings,
    WithMq,
    ZonalGains,
    register_action,
    to_range,
)
from gfm_env.areas import AREAS, gfm_area_index
from gfm_env.config import make_config
from gfm_env.devices import ModelConfig
from gfm_env.paper import MP_RANGE
from gfm_env.scenarios import default_disturbance
from gfm_env.simulator import get_system, simulate
from gfm_env.system import System


@pytest.mark.parametrize("kind", [CommonGain(MP_RANGE), ZonalGains(MP_RANGE), PerGFMGains(MP_RANGE),
                                  WithMq(MP_RANGE, inner=ZonalGains(MP_RANGE), mq_range=(0.01, 0.1))])
def test_each_kind_maps_actions_onto_its_ranges_and_back(kind):
    a = np.random.default_rng(0).uniform(-1, 1, (6, kind.n_actions))
    settings = kind.settings(a)
    assert kind.space().shape == (kind.n_actions,)
    assert np.all((settings.mp >= MP_RANGE[0]) & (settings.mp <= MP_RANGE[1]))
    np.testing.assert_allclose(kind.actions(settings), a, atol=1e-12)
    clipped = kind.settings(np.full((1, kind.n_actions), 3.0))
    assert np.all(clipped.mp == MP_RANGE[1])  # out of range is clipped to the bound


def test_the_config_flags_and_the_action_name_give_the_same_kind():
    assert make_config(zonal=True).action == "zonal" and make_config(action="zonal").n_actions == len(AREAS)
    assert make_config(per_gfm=True, tune_mq=True).n_actions == 36
    with pytest.raises(ValueError, match=r"action must be one of \['common', 'per_gfm', 'zonal'"):
        make_config(action="nosuch")
    with pytest.raises(ValueError, match="zonal=True asks for action='zonal'"):
        make_config(action="per_gfm", zonal=True)


def test_a_new_action_kind_is_a_class_and_a_registration_line():
    @register_action
    @dataclass(frozen=True)
    class TwoZones(ActionKind):
        """NETS and NYPS share one gain, the three equivalent areas the other."""

        name: ClassVar[str] = "two_zones_test"
        size: ClassVar[int] = 2

        def settings(self, actions):
            a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
            zone = np.where(gfm_area_index() < 2, 0, 1)
            return Settings(to_range(a, self.mp_range)[:, zone])

    try:
        gym.register("test/DroopTwoZones-v0", entry_point="gfm_env.env:DroopTuningEnv",
                     kwargs={"action": "two_zones_test"})
        env = gym.make("test/DroopTwoZones-v0")
        assert env.action_space.shape == (2,)
        env.reset(seed=0)
        *_, info = env.step(np.array([-1.0, 1.0], dtype=np.float32))
        assert info["stable"] and info["mp"] == pytest.approx(np.mean(np.where(gfm_area_index() < 2, *MP_RANGE)))
    finally:
        ACTION_KINDS.pop("two_zones_test", None)
        gym.registry.pop("test/DroopTwoZones-v0", None)
    with pytest.raises(ValueError, match="must subclass ActionKind and set a name"):
        register_action(int)


def test_per_row_gfm_scalars_equal_a_system_built_with_them():
    """``simulate(gfm={...})``: each row runs as if its system had that REGFM_A1 value (the
    equilibrium does not depend on these scalars), bit for bit."""
    system = get_system("S1")
    rows = simulate(system, default_disturbance(), np.full(2, 0.011), gfm={"kiv": np.array([8.0, 12.0]), "mq": 0.04})
    for b, kiv in enumerate((8.0, 12.0)):
        alone = simulate(System("S1", ModelConfig().replace(kiv=kiv, mq=0.04)), default_disturbance(), 0.011)
        assert np.array_equal(rows.dw_gfm[b], alone.dw_gfm[0])
    legacy = simulate(system, default_disturbance(), 0.011, mq=0.04)
    assert np.array_equal(legacy.dw_gfm, simulate(system, default_disturbance(), 0.011, gfm={"mq": 0.04}).dw_gfm)
    with pytest.raises(ValueError, match="not a per-row REGFM_A1 scalar; those are"):
        simulate(system, default_disturbance(), 0.011, gfm={"Xe": 0.1})
    with pytest.raises(ValueError, match="TPf must be finite and > 0"):
        simulate(system, default_disturbance(), 0.011, gfm={"TPf": 0.0})
