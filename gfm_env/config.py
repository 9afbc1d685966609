"""The environment's configuration: :class:`EnvConfig`, and strict coercion of its arguments.

``gym.make(id, **kwargs)`` hands its keyword arguments to :func:`make_config`, which
turns them into an :class:`EnvConfig` or raises at construction:

- ``TypeError`` naming the argument when its type is wrong: booleans must be ``bool``,
  integers ``int`` (a ``bool`` is not an integer here), reals ``int`` or ``float``, names
  ``str``; nested configurations are checked field by field (``model.gfm.Xe``);
- ``ValueError`` naming the argument and its allowed range or choices otherwise.

``model`` accepts a :class:`~gfm_env.devices.ModelConfig`, a preset name
(:data:`gfm_env.devices.PRESETS`) or a dict of its fields (nested dicts for ``gfm`` and
``sizing``), and ``machines="detailed"`` is a shortcut for its ``machines`` field (the
grid's DYR models, :mod:`gfm_env.machines`); ``cost`` a :class:`~gfm_env.metrics.CostSpec` or a dict; ``sampler`` a
:class:`~gfm_env.scenarios.DisturbanceSampler` or a dict. Lists stand for tuples. This is
what makes an ``EnvSpec`` JSON round trip (``gym.make(EnvSpec.from_json(spec.to_json()))``)
rebuild the same environment: JSON turns the dataclasses into dicts and tuples into lists.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
import warnings
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from gfm_env.actions import action_kind, check_action
from gfm_env.devices import PRESETS, ModelConfig, preset
from gfm_env.grid import DEFAULT_GRID, Grid, as_grid, is_default
from gfm_env.metrics import ROCOF_WINDOW_S, CostSpec
from gfm_env.paper import MP_RANGE, N_EVENTS
from gfm_env.scenarios import DisturbanceSampler

#: Range of the common Q-V droop gain ``mq`` that ``tune_mq=True`` adds to the action
#: [pu V / pu Q]: a 1-10 % reactive-power droop, the span grid codes and inverter
#: settings use (REGFM_A1's default here is 0.05, the WECC model specification's example).
MQ_RANGE = (0.01, 0.1)
#: Longest event window [s]: ten minutes at the 10-ms sampling is 60,001 samples a row.
MAX_T_END = 600.0
#: Longest episode [events].
MAX_EVENTS = 1_000_000


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an environment (the arguments of :class:`~gfm_env.env.DroopTuningEnv`).

    The defaults are the newest env version's (:data:`gfm_env.LATEST`); each older version
    is a set of overrides of them (:data:`gfm_env.VERSIONS`). Every field is checked when
    the configuration is made: types, ranges, and the rules between fields.

    Attributes:
        grid: The grid: a shipped one's name (:data:`gfm_env.grid.GRIDS`: ``"ieee68"``, the
            default, ``"ieee68_tf"``, ``"ieee39"``, ``"kundur"``) or a
            :class:`~gfm_env.grid.Grid` (``Grid.from_psse`` reads your own RAW + DYR). It sizes
            the per-GFM and zonal actions and the topology and area one-hots, and names the
            topologies, areas and events.
        schedule: ``"fixed"`` (always ``topology``), ``"case"`` (paper case ``case``) or
            ``"random"`` (a random topology at reset, switching with ``switch_probability``
            before each event).
        topology: Topology of the fixed schedule (one of the grid's).
        case: Switching case for ``schedule="case"`` (the paper's 1, 2 or 3; the grid's
            :attr:`~gfm_env.grid.Grid.cases`).
        disturbance: ``"paper"`` (the repeatable load pulse) or ``"random"`` (one drawn
            each step by ``sampler`` from the env's generator).
        n_events: Events per episode, the only source of the episode length: the env
            truncates after this many steps (registration sets no other time limit).
        mp_range: Gain range the action [-1, 1] maps onto [pu].
        action: The action kind (:data:`gfm_env.actions.ACTION_KINDS`): ``"common"`` (one
            gain), ``"zonal"``, ``"per_gfm"``, or one registered with
            :func:`gfm_env.actions.register_action`.
        per_gfm: Deprecated spelling of ``action="per_gfm"`` (one gain per GFM): ``True``
            warns and is normalised to it, so the field itself is always False.
        zonal: Deprecated spelling of ``action="zonal"`` (one gain per area, shared by the
            area's GFMs), normalised the same way; exclusive with ``per_gfm``.
        tune_mq: Add one action, the Q-V droop ``mq`` of every GFM, mapped onto ``mq_range``
            (last action).
        mq_range: Range of ``mq`` under ``tune_mq`` [pu V / pu Q]; positive and increasing.
        event_area: Confine random events to one area: an area name (of the grid's), or
            ``"random"`` for an area drawn (uniformly) before each event; load changes at that area's load
            buses, trips among its own lines (an area without a trippable line gets load
            changes only). None: events anywhere. Needs ``disturbance="random"``.
        observe_area: Append a one-hot of the area of the *next* event (needs ``event_area``).
        observe_topology: Append a one-hot of the current topology to the observation.
        observe_progress: Show the fraction of the episode elapsed (the v0-v2 ids; off from
            v3 on: in the paper cases it is a clock for the fixed topology switch).
        unstable_penalty: J charged for an unstable event under ``penalty="constant"``
            (reward = -penalty).
        penalty: How an unstable event is charged. ``"constant"`` (the v0 ids): J =
            ``unstable_penalty``, which a large stable event can exceed. ``"capped"``
            (v1 on, the default): every normalised term of a stable event is capped at
            :data:`gfm_env.evaluate.TERM_CAP` (25, the observation's clip) before
            weighting, and an unstable event costs ``(TERM_CAP + 1) x Σw`` (1092.04 with
            the paper's weights), so it always costs more than any stable event
            (:func:`gfm_env.evaluate.charged_cost`).
        terminate_on_instability: End the episode at an unstable event.
        switch_probability: Chance per event that the random schedule switches topology.
        normalise: ``"scenario"``: terms divided by the paper event's terms at the
            baseline gain in the same topology; ``"event"``: by the same event's own terms
            at the baseline gain (one extra simulation per event), falling back to the
            scenario's where that run is unstable or leaves a term at 0
            (:func:`gfm_env.evaluate.event_references`).
        t_end: Window of one event [s]; longer than the 0.5-s RoCoF window.
        model: Model configuration.
        cost: Cost definition (weights, frequency signal).
        sampler: Random event distribution.
    """

    grid: str | Grid = DEFAULT_GRID
    schedule: Literal["fixed", "case", "random"] = "fixed"
    topology: str = "S1"
    case: int = 1
    disturbance: Literal["paper", "random"] = "paper"
    n_events: int = N_EVENTS
    mp_range: tuple[float, float] = MP_RANGE
    action: str = "common"
    per_gfm: bool = False
    zonal: bool = False
    tune_mq: bool = False
    mq_range: tuple[float, float] = MQ_RANGE
    event_area: str | None = None
    observe_area: bool = False
    observe_topology: bool = False
    observe_progress: bool = False
    unstable_penalty: float = 100.0
    penalty: Literal["constant", "capped"] = "capped"
    terminate_on_instability: bool = False
    switch_probability: float = 0.05
    normalise: Literal["scenario", "event"] = "scenario"
    t_end: float = 10.0
    model: ModelConfig = field(default_factory=ModelConfig)
    cost: CostSpec = field(default_factory=CostSpec)
    sampler: DisturbanceSampler = field(default_factory=DisturbanceSampler)

    def __post_init__(self) -> None:
        check_types(self)
        try:
            g = as_grid(self.grid)
        except ValueError as err:
            raise ValueError(str(err)) from None
        g.check_topology(self.topology)
        if self.model.machines == "detailed" and not g.dyr:
            raise ValueError(f"machines='detailed' needs the grid's DYR models; grid {g.name!r} has none (a PSS/E grid "
                             "has them: grid='ieee68_tf', 'ieee39', 'kundur', or Grid.from_psse)")
        if self.case not in g.cases and (self.schedule == "case" or g.cases):
            raise ValueError(f"case must be one of {sorted(g.cases)} (grid {g.name}), got {self.case!r}")
        if self.n_events <= 0:
            raise ValueError(f"n_events must be a positive integer, got {self.n_events!r}")
        lo, hi = self.mp_range
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"mp_range must be finite with 0 < low < high [pu], got {self.mp_range!r}")
        if not (math.isfinite(self.unstable_penalty) and self.unstable_penalty > 0):
            raise ValueError(f"unstable_penalty must be finite and > 0, got {self.unstable_penalty!r}")
        if not 0.0 <= self.switch_probability <= 1.0:
            raise ValueError(f"switch_probability must be in [0, 1], got {self.switch_probability!r}")
        if not (math.isfinite(self.t_end) and ROCOF_WINDOW_S < self.t_end <= MAX_T_END):
            raise ValueError(f"t_end must be longer than the {ROCOF_WINDOW_S}-s RoCoF window and at most "
                             f"{MAX_T_END} s [s], got {self.t_end!r}")
        if self.n_events > MAX_EVENTS:
            raise ValueError(f"n_events must be at most {MAX_EVENTS:,}, got {self.n_events!r}")
        if self.cost.v_inertia != 1.0:
            raise ValueError(f"cost.v_inertia has no effect on the reward, so only 1.0 is taken (got "
                             f"{self.cost.v_inertia!r}): it scales E_avg and the reference E_avg the term is divided "
                             f"by alike, so J is the same for every value. gfm_env.metrics.cost_terms(v_inertia=...) "
                             f"scales the raw term")
        if self.per_gfm and self.zonal:
            raise ValueError("per_gfm and zonal are exclusive: one gain per GFM or one per area")
        check_action(self.action)
        for flag in ("per_gfm", "zonal"):
            if getattr(self, flag):
                if self.action not in ("common", flag):
                    raise ValueError(f"{flag}=True asks for action={flag!r}, not action={self.action!r}")
                warnings.warn(f"{flag}=True is deprecated; write action={flag!r}", DeprecationWarning, stacklevel=3)
                object.__setattr__(self, "action", flag)
                object.__setattr__(self, flag, False)  # one spelling: the two compare equal and hash the same
        lo, hi = self.mq_range
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"mq_range must be positive and increasing (0 < low < high) [pu V / pu Q], "
                             f"got {self.mq_range!r}")
        if self.event_area is not None:
            if self.event_area != "random" and self.event_area not in g.areas:
                raise ValueError(f"event_area must be None, 'random' or one of {list(g.areas)} (grid {g.name}), "
                                 f"got {self.event_area!r}")
            if self.disturbance != "random":
                raise ValueError("event_area needs disturbance='random' (the paper event changes every load)")
        if self.observe_area and self.event_area is None:
            raise ValueError("observe_area needs event_area ('random' or an area name)")
        try:
            self.sampler.check(g)
        except ValueError as err:
            raise ValueError(f"sampler.{err}") from None

    def _canonical_fields(self) -> dict[str, Any]:
        """The fields as :func:`gfm_env.provenance.content_hash` sees them, so that every
        configuration made before the grid field hashes as it did: ``per_gfm`` and ``zonal``
        as the action kind they stood for (whichever spelling made it), the default grid
        left out (another grid by its name and data hash), and the sampler's lines as the
        grid's catalogue they stand for when it names none."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        fields["per_gfm"], fields["zonal"] = self.action == "per_gfm", self.action == "zonal"
        if is_default(self.grid):
            del fields["grid"]
        else:
            fields["grid"] = as_grid(self.grid)
        fields["sampler"] = dataclasses.replace(self.sampler, trippable=self.sampler.lines(as_grid(self.grid)))
        return fields

    @property
    def the_grid(self) -> Grid:
        """The :class:`~gfm_env.grid.Grid` ``grid`` names."""
        return as_grid(self.grid)

    @property
    def n_gains(self) -> int:
        """Droop-gain actions: 35 per GFM, 5 per area, 1 shared (or the kind's)."""
        return action_kind(self).n_gains

    @property
    def n_actions(self) -> int:
        return action_kind(self).n_actions


def make_config(**kwargs: Any) -> EnvConfig:
    """An :class:`EnvConfig` from keyword arguments (see the module docstring for what each accepts).

    Raises:
        ValueError: An unknown argument, or a value out of its range.
        TypeError: A value of the wrong type.
    """
    known = set(EnvConfig.__dataclass_fields__)
    machines = kwargs.pop("machines", None)
    unknown = sorted(set(kwargs) - known)
    if unknown:
        raise ValueError(f"unknown argument(s) {unknown}; DroopTuningEnv takes {sorted(known | {'machines'})}")
    if "model" in kwargs:
        kwargs["model"] = as_model_config(kwargs["model"])
    if machines is not None:  # the shortcut for model.machines
        if not isinstance(machines, str):
            raise TypeError(f"machines must be a str, got {type(machines).__name__}")
        kwargs["model"] = kwargs.get("model", ModelConfig()).replace(machines=machines)
    if "cost" in kwargs:
        kwargs["cost"] = from_mapping(CostSpec, kwargs["cost"], "cost")
    if "sampler" in kwargs:
        kwargs["sampler"] = from_mapping(DisturbanceSampler, kwargs["sampler"], "sampler")
    return EnvConfig(**{k: _tuples(v) for k, v in kwargs.items()})


def as_model_config(value: Any, name: str = "model") -> ModelConfig:
    """A :class:`ModelConfig` from itself, a preset name or a dict of its fields."""
    if isinstance(value, str):
        if value not in PRESETS:
            raise ValueError(f"{name} must be a ModelConfig, a dict or a preset name {PRESETS}, got {value!r}")
        return preset(value)
    return from_mapping(ModelConfig, value, name)


def from_mapping(cls: type, value: Any, name: str) -> Any:
    """An instance of the dataclass ``cls`` from itself or a dict of its fields (recursively).

    Raises:
        TypeError: ``value`` is neither, or a field has the wrong type.
        ValueError: A key is not a field of ``cls``, or a value is out of its range.
    """
    if isinstance(value, cls):
        check_types(value, name)
        return value
    if not isinstance(value, dict):
        raise TypeError(f"{name} must be a {cls.__name__} or a dict of its fields, got {type(value).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(value) - names)
    if unknown:
        raise ValueError(f"{name} has unknown field(s) {unknown}; {cls.__name__} takes {sorted(names)}")
    hints = _hints(cls)
    kwargs = {}
    for key, item in value.items():
        hint = hints[key]
        kwargs[key] = from_mapping(hint, item, f"{name}.{key}") if dataclasses.is_dataclass(hint) else _tuples(item)
    _check_values(cls, kwargs, name)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as err:
        raise type(err)(f"{name}: {err}") from None


def check_types(obj: Any, name: str = "") -> None:
    """Check every field of the dataclass ``obj`` against its annotation (recursively).

    Raises:
        TypeError: A field's value has the wrong type; the message names the field.
    """
    _check_values(type(obj), {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}, name)
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value) and not isinstance(value, Grid):  # a grid is data, checked when built
            check_types(value, f"{name}.{f.name}" if name else f.name)


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _check_values(cls: type, values: dict[str, Any], prefix: str) -> None:
    hints = _hints(cls)
    for key, value in values.items():
        label = f"{prefix}.{key}" if prefix else key
        if not _fits(value, hints[key]):
            # A name outside its choices is a bad value; anything else is a bad type.
            error = ValueError if isinstance(value, str) and typing.get_origin(hints[key]) is Literal else TypeError
            raise error(f"{label} must be {_describe(hints[key])}, got {value!r} ({type(value).__name__})")


def _fits(value: Any, hint: Any) -> bool:
    """Whether ``value`` has the type ``hint`` (the annotations this package uses)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return True
    if hint is bool:
        return isinstance(value, (bool, np.bool_))
    if hint is int:
        return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if hint is float:
        return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    if hint is str:
        return isinstance(value, str)
    if hint is type(None):
        return value is None
    if origin is Literal:
        return isinstance(value, str) and value in args if all(isinstance(a, str) for a in args) else value in args
    if origin in (typing.Union, types.UnionType):
        return any(_fits(value, a) for a in args)
    if origin is tuple:
        if not isinstance(value, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_fits(v, args[0]) for v in value)
        return len(value) == len(args) and all(_fits(v, a) for v, a in zip(value, args))
    if origin is dict:
        return isinstance(value, dict) and all(_fits(k, args[0]) and _fits(v, args[1]) for k, v in value.items())
    if dataclasses.is_dataclass(hint):
        return isinstance(value, hint)
    return isinstance(value, origin or hint)


def _describe(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a tuple of {_describe(args[0])}"
        return f"a tuple of {len(args)} ({', '.join(_describe(a) for a in args)})"
    if origin is dict:
        return f"a dict of {_describe(args[0])} to {_describe(args[1])}"
    names = {bool: "a bool", int: "an int", float: "a real number", str: "a str", type(None): "None"}
    return names.get(hint, getattr(hint, "__name__", str(hint)))


def _tuples(value: Any) -> Any:
    """Lists (JSON's tuples) and arrays as tuples, recursively; everything else unchanged."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuples(v) for k, v in value.items()}
    return value
