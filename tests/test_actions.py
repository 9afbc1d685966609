"""Action kinds as types: each owns its space, its map and the inverse, and a new one is a class
and a registration line; per-row REGFM_A1 scalars in the simulator."""

import dataclasses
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
from gfm_env.provenance import content_hash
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


def test_the_old_flags_are_a_deprecated_spelling_of_the_action_name():
    """``per_gfm=True`` and ``zonal=True`` warn, naming the new spelling, and make the very
    configuration ``action=`` makes: equal, the same hash, and ``replace`` works on it."""
    for flag in ("per_gfm", "zonal"):
        with pytest.warns(DeprecationWarning, match=f"{flag}=True is deprecated; write action='{flag}'"):
            old = make_config(**{flag: True}, tune_mq=True)
        new = make_config(action=flag, tune_mq=True)
        assert old == new and hash(old) == hash(new) and content_hash(old) == content_hash(new)
        assert not old.per_gfm and not old.zonal and old.action == flag
        assert dataclasses.replace(old, action="common") == make_config(tune_mq=True)
    assert make_config(action="zonal").n_actions == len(AREAS)
    assert make_config(action="per_gfm", tune_mq=True).n_actions == 36
    with pytest.raises(ValueError, match=r"action must be one of \['common', 'per_gfm', 'zonal'"):
        make_config(action="nosuch")
    with pytest.raises(ValueError, match="zonal=True asks for action='zonal'"):
        make_config(action="per_gfm", zonal=True)


#: content_hash(make_config(**ENV_IDS[id])) of every registered id, computed before the flags
#: became a deprecated spelling (commit a3bcc04): what stamps and caches of existing results hold.
CONFIG_HASHES = {
    "gfm_env/DroopTuning-v0": "9560911423b7ba4d",
    "gfm_env/DroopTuning-v1": "a0527df617cbf2c1",
    "gfm_env/DroopTuning-v2": "f90fd1f981f74ed6",
    "gfm_env/DroopTuning-v3": "8b1b87d2bae48d3c",
    "gfm_env/DroopTuningLocal-v1": "0c41f08dd67e1167",
    "gfm_env/DroopTuningLocal-v2": "492a20cea66c9934",
    "gfm_env/DroopTuningLocal-v3": "67d20b113a25489d",
    "gfm_env/DroopTuningMIMO-v0": "caf8dfcffdf3b977",
    "gfm_env/DroopTuningMIMO-v1": "0e71695cae8e2718",
    "gfm_env/DroopTuningMIMO-v2": "a99862151c04b882",
    "gfm_env/DroopTuningMIMO-v3": "dd3fc53274e6e908",
    "gfm_env/DroopTuningPQ-v1": "37153d9d405fd201",
    "gfm_env/DroopTuningPQ-v2": "b657ec1ef8958581",
    "gfm_env/DroopTuningPQ-v3": "fe710dcc6ef28929",
    "gfm_env/DroopTuningRandom-v0": "f5e6c01383fde09f",
    "gfm_env/DroopTuningRandom-v1": "4dd20c1448d9056d",
    "gfm_env/DroopTuningRandom-v2": "8f991eedd5dc5ad0",
    "gfm_env/DroopTuningRandom-v3": "c996d8b7bb2b0548",
    "gfm_env/DroopTuningSwitching-v0": "34357b765a74260f",
    "gfm_env/DroopTuningSwitching-v1": "78bdfef585b25584",
    "gfm_env/DroopTuningSwitching-v2": "f359982bd3ac8763",
    "gfm_env/DroopTuningSwitching-v3": "cc67eb030e3083b9",
    "gfm_env/DroopTuningZonal-v1": "2a48e90de5da0c62",
    "gfm_env/DroopTuningZonal-v2": "6b0103e8811a3cfb",
    "gfm_env/DroopTuningZonal-v3": "ec741c01c55c1f02"
}


def test_every_registered_config_hashes_as_before_the_action_field_was_the_one_spelling():
    assert {k: content_hash(make_config(**v)) for k, v in gfm_env.ENV_IDS.items()} == CONFIG_HASHES


def test_a_new_kind_of_the_same_size_never_gets_another_kinds_cached_cost(tmp_path):
    """The vector oracle's key names the action kind, so a kind registered with the size of
    an existing one (5, as zonal) simulates its own costs, even on the same cache folder."""
    from gfm_env.env import event_plan
    from gfm_env.experiments.mimo_oracle import VectorCostTable

    @register_action
    @dataclass(frozen=True)
    class ReversedZones(ZonalGains):
        """The zonal gains, areas in reverse order."""

        name: ClassVar[str] = "reversed_zones_test"

        def settings(self, actions):
            return super().settings(np.asarray(actions, dtype=float)[:, ::-1])

    try:
        zonal_cfg, reversed_cfg = make_config(action="zonal", n_events=1), make_config(action="reversed_zones_test",
                                                                                       n_events=1)
        event = event_plan(zonal_cfg, 0)
        action = np.array([[-1.0, -0.5, 0.0, 0.5, 1.0]])
        zonal = VectorCostTable(zonal_cfg, tmp_path)
        J_zonal = zonal.cost(event, action)
        zonal.save()
        other = VectorCostTable(reversed_cfg, tmp_path)
        assert other.key != zonal.key and other.path != zonal.path
        J_other = other.cost(event, action)
        assert other.n_simulated == 1 and J_other[0] != J_zonal[0]  # its own simulation, not zonal's cached J
        assert VectorCostTable(zonal_cfg, tmp_path).cost(event, action)[0] == J_zonal[0]  # zonal's own entry
    finally:
        ACTION_KINDS.pop("reversed_zones_test", None)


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
