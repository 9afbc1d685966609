"""Action kinds: how an env's action vector in [-1, 1] becomes the settings of a grid's GFMs.

Each kind owns its space, the map from actions to settings (:meth:`ActionKind.settings`)
and back (:meth:`ActionKind.actions`), and the ``info`` keys it adds. The env asks its
configuration for its kind (:func:`action_kind`) and never looks inside it, so a new kind
is a class and a registration (:func:`register_action`), with nothing to change in the
env, the simulator, the oracles or the agents:

- ``"common"`` (:class:`CommonGain`): one P-f droop gain for every GFM, ``Box(-1, 1, (1,))``;
- ``"zonal"`` (:class:`ZonalGains`): one gain per area of the grid (:attr:`gfm_env.grid.Grid.areas`;
  5 on the 68-bus);
- ``"per_gfm"`` (:class:`PerGFMGains`): one gain per GFM (site order; 35 on the 68-bus);
- :class:`WithMq` around any of them (``tune_mq=True``): one more action, the Q-V droop mq
  of every GFM.

Settings are :class:`Settings`: the droop gains, (B,) shared by the GFMs of a row or
(B, n_gfm) per GFM, and per-row overrides of named REGFM_A1 scalars that
:func:`gfm_env.simulator.simulate` applies (``{"mq": (B,)}``). Every map is linear,
``x = lo + (a + 1)(hi - lo)/2`` on its range, the action clipped to [-1, 1] first.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

from gfm_env.grid import DEFAULT_GRID, Grid, as_grid
from gfm_env.paper import MP_RANGE


@dataclass(frozen=True)
class Settings:
    """What a batch of actions sets.

    Attributes:
        mp: P-f droop gains [pu]: (B,) one per row, or (B, n_gfm) per row and GFM.
        overrides: Per-row REGFM_A1 scalars by name, each (B,) (``"mq"`` [pu V / pu Q]).
    """

    mp: np.ndarray
    overrides: dict[str, np.ndarray] = field(default_factory=dict)


def to_range(a: np.ndarray, value_range: tuple[float, float]) -> np.ndarray:
    """Actions in [-1, 1] onto ``value_range`` (linearly)."""
    lo, hi = value_range
    return lo + 0.5 * (a + 1.0) * (hi - lo)


def from_range(x: np.ndarray, value_range: tuple[float, float]) -> np.ndarray:
    """The inverse of :func:`to_range`."""
    lo, hi = value_range
    return 2.0 * (np.asarray(x, dtype=float) - lo) / (hi - lo) - 1.0


@dataclass(frozen=True)
class ActionKind:
    """Base of the action kinds: :attr:`n_gains` actions, each mapped onto ``mp_range``.

    Attributes:
        mp_range: The gain range the actions map onto [pu].
        grid: The grid whose GFMs the actions set (a name or a Grid; default the 68-bus).
    """

    mp_range: tuple[float, float]
    grid: str | Grid = DEFAULT_GRID
    #: The kind's name in :data:`ACTION_KINDS` (what ``EnvConfig.action`` takes).
    name: ClassVar[str] = ""
    #: Actions of the droop gains of a kind of fixed size (a kind sized by the grid overrides :attr:`n_gains`).
    size: ClassVar[int] = 1

    @property
    def the_grid(self) -> Grid:
        return as_grid(self.grid)

    @property
    def n_actions(self) -> int:
        return self.n_gains

    @property
    def n_gains(self) -> int:
        """The actions that set droop gains."""
        return self.size

    def space(self) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (self.n_actions,), dtype=np.float32)

    def settings(self, actions: np.ndarray) -> Settings:
        """The settings of a batch of actions (B, n_actions), clipped to [-1, 1]."""
        raise NotImplementedError

    def actions(self, settings: Settings) -> np.ndarray:
        """The actions (B, n_actions) that give ``settings`` (within the ranges)."""
        raise NotImplementedError

    def info(self, actions: np.ndarray, settings: Settings, row: int) -> dict[str, Any]:
        """What the env's ``info`` reports of row ``row`` beyond the mean gain ``mp``."""
        return {}


@dataclass(frozen=True)
class CommonGain(ActionKind):
    """One droop gain for every GFM: ``Box(-1, 1, (1,))``."""

    name: ClassVar[str] = "common"
    size: ClassVar[int] = 1

    def settings(self, actions: np.ndarray) -> Settings:
        a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        return Settings(to_range(a[:, :1], self.mp_range)[:, 0])

    def actions(self, settings: Settings) -> np.ndarray:
        return from_range(np.asarray(settings.mp, dtype=float).reshape(-1, 1), self.mp_range)


@dataclass(frozen=True)
class ZonalGains(ActionKind):
    """One droop gain per area of the grid, shared by the area's GFMs: ``Box(-1, 1, (n_areas,))``."""

    name: ClassVar[str] = "zonal"

    @property
    def n_gains(self) -> int:
        return len(self.the_grid.areas)

    def settings(self, actions: np.ndarray) -> Settings:
        a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        return Settings(to_range(a[:, :self.n_gains], self.mp_range)[:, self.the_grid.gfm_area_index])

    def actions(self, settings: Settings) -> np.ndarray:
        mp = np.asarray(settings.mp, dtype=float)
        index = self.the_grid.gfm_area_index
        return from_range(np.stack([mp[:, index == k].mean(axis=1) for k in range(self.n_gains)], axis=1),
                          self.mp_range)

    def info(self, actions: np.ndarray, settings: Settings, row: int) -> dict[str, Any]:
        a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        return {"mp_per_gfm": settings.mp[row].copy(), "mp_per_area": to_range(a[row, :self.n_gains], self.mp_range)}


@dataclass(frozen=True)
class PerGFMGains(ActionKind):
    """One droop gain per GFM of the grid (site order): ``Box(-1, 1, (n_gfm,))``."""

    name: ClassVar[str] = "per_gfm"

    @property
    def n_gains(self) -> int:
        return self.the_grid.n_gfm

    def settings(self, actions: np.ndarray) -> Settings:
        a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        return Settings(to_range(a[:, :self.n_gains], self.mp_range))

    def actions(self, settings: Settings) -> np.ndarray:
        return from_range(np.asarray(settings.mp, dtype=float), self.mp_range)

    def info(self, actions: np.ndarray, settings: Settings, row: int) -> dict[str, Any]:
        return {"mp_per_gfm": settings.mp[row].copy()}


@dataclass(frozen=True)
class WithMq(ActionKind):
    """Another kind with one more action, the Q-V droop mq of every GFM, mapped onto ``mq_range``.

    Attributes:
        inner: The kind of the droop-gain actions (the first ``inner.n_actions``).
        mq_range: The range of mq [pu V / pu Q].
    """

    inner: ActionKind = field(default_factory=lambda: CommonGain(MP_RANGE))
    mq_range: tuple[float, float] = (0.01, 0.1)
    name: ClassVar[str] = "with_mq"

    @property
    def n_actions(self) -> int:
        return self.inner.n_actions + 1

    @property
    def n_gains(self) -> int:
        return self.inner.n_gains

    def settings(self, actions: np.ndarray) -> Settings:
        a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        base = self.inner.settings(a[:, :-1])
        return Settings(base.mp, {**base.overrides, "mq": to_range(a[:, -1], self.mq_range)})

    def actions(self, settings: Settings) -> np.ndarray:
        return np.concatenate([self.inner.actions(settings), from_range(settings.overrides["mq"],
                                                                        self.mq_range)[:, None]], axis=1)

    def info(self, actions: np.ndarray, settings: Settings, row: int) -> dict[str, Any]:
        return {**self.inner.info(np.asarray(actions)[:, :-1], settings, row),
                "mq": float(settings.overrides["mq"][row])}


#: The droop-gain kinds by name (what ``EnvConfig.action`` takes); :func:`register_action` adds one.
ACTION_KINDS: dict[str, type[ActionKind]] = {k.name: k for k in (CommonGain, ZonalGains, PerGFMGains)}


def register_action(cls: type[ActionKind]) -> type[ActionKind]:
    """Add an action kind (a subclass of :class:`ActionKind` with a ``name``); usable as a decorator.

    Raises:
        ValueError: The class has no name, or the name is taken by another class.
    """
    if not (isinstance(cls, type) and issubclass(cls, ActionKind) and cls.name):
        raise ValueError(f"an action kind must subclass ActionKind and set a name, got {cls!r}")
    if ACTION_KINDS.get(cls.name, cls) is not cls:
        raise ValueError(f"action kind {cls.name!r} is taken by {ACTION_KINDS[cls.name].__name__}")
    ACTION_KINDS[cls.name] = cls
    return cls


def check_action(name: str) -> type[ActionKind]:
    """The kind called ``name``.

    Raises:
        ValueError: An unknown name; the message lists the known ones.
    """
    if name not in ACTION_KINDS:
        raise ValueError(f"action must be one of {sorted(ACTION_KINDS)} (gfm_env.actions.register_action adds one), "
                         f"got {name!r}")
    return ACTION_KINDS[name]


def action_kind(cfg: Any) -> ActionKind:
    """The action kind of an env configuration (its ``action`` on its ``grid``, and ``tune_mq``)."""
    grid = getattr(cfg, "grid", DEFAULT_GRID)
    kind = check_action(cfg.action)(tuple(cfg.mp_range), grid)
    return WithMq(tuple(cfg.mp_range), grid, inner=kind, mq_range=tuple(cfg.mq_range)) if cfg.tune_mq else kind


__all__ = ["Settings", "ActionKind", "CommonGain", "ZonalGains", "PerGFMGains", "WithMq", "ACTION_KINDS",
           "register_action", "check_action", "action_kind", "to_range", "from_range"]
