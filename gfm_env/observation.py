"""The DroopTuning observation layout, defined once: named slices with their meanings.

The env builds observations with :meth:`ObservationLayout.pack`, agents read them with
:meth:`ObservationLayout.unpack`, and tests and reports index them through the slices;
no other module knows where a field sits.

Layout (float32, in this order):

=============  ==========================  =====================================================
field          size                        meaning
=============  ==========================  =====================================================
``action``     n_actions (1, 5, 35; +1     last action applied, in [-1, 1]
               with mq)
``J``          1                           last cost over :data:`gfm_env.paper.J_REFERENCE`
                                           (42.0015, the paper weights' sum: the J of the
                                           baseline gain with those weights), clipped to
                                           [0, OBS_CAP]; the same divisor whatever weights
                                           the env's cost has
``terms``      4 (E_avg, R_mean, R_max,    last normalised cost terms, clipped to [0, OBS_CAP]
               F_final)
``progress``   1, optional (v0-v2)         fraction of the episode elapsed, in [0, 1]
``topology``   the grid's topologies (4:   one-hot of the topology the *next* event happens in
               S1-S4), optional
``area``       the grid's areas (5: NETS   one-hot of the area the *next* event happens in
               ... AREA5), optional        (localised events, ``observe_area``)
=============  ==========================  =====================================================

After ``reset`` everything but ``progress`` (0) is 0: no event has happened yet, so
``J == 0`` marks the first observation of an episode in every layout (an event's J is
always > 0). The v0-v2 ids show ``progress``; from v3 on it is left out by default: in
the paper cases it is a clock that tells a policy when the fixed topology switch comes.

The fields are :data:`PARTS` (:class:`Part`: name, size, bounds, optional), and a layout
is the parts it has laid end to end (:attr:`ObservationLayout.parts`): the slices, the
size and the space come from them, and a field is looked up by name
(:meth:`ObservationLayout.slice_of`, :meth:`ObservationLayout.of`), an unknown name being
an error that lists the known ones. The fields ``action``, ``J`` and ``terms`` sit at the
same place in every layout; the optional ones follow. Two layouts can have the same size (progress with topology, and
area alone), so :meth:`ObservationLayout.infer` takes the fields a reader needs.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from gfm_env.areas import AREAS
from gfm_env.metrics import TERMS
from gfm_env.paper import J_REFERENCE, TOPOLOGIES

#: The 68-bus's topology names in one-hot order (another grid's are its own).
TOPOLOGY_NAMES = tuple(TOPOLOGIES)
#: Clip of the cost and its normalised terms in the observation (J of the baseline gain is 42).
OBS_CAP = 25.0


@dataclass(frozen=True)
class Observation:
    """The fields of a batch of observations, one row per environment.

    Attributes:
        action: Last action(s) applied, in [-1, 1], (n, n_actions).
        J: Cost of the last event (0 before the first event, at most OBS_CAP x 42), (n,).
        terms: Normalised cost terms of the last event, (n, 4).
        progress: Fraction of the episode elapsed, (n,), when observed (v0-v2), else None.
        topology: Index into the layout's topologies (S1-S4) of the next event's topology
            when observed, else None.
        area: Index into the layout's areas of the next event's area when observed, else None.
    """

    action: np.ndarray
    J: np.ndarray
    terms: np.ndarray
    progress: np.ndarray | None
    topology: np.ndarray | None
    area: np.ndarray | None = None


@dataclass(frozen=True)
class Part:
    """One field of the observation: its size, its bounds and what it means.

    Attributes:
        name: The field's name (an :class:`Observation` attribute, an :class:`ObservationLayout` slice).
        size: Values it takes (``None``: the env's ``n_actions``; a name: as many as the
            layout's attribute of that name holds, its topologies or areas).
        low, high: Bounds of each value in the observation space.
        optional: Whether a layout may leave it out (the ``observe_<name>`` flag).
    """

    name: str
    size: int | str | None
    low: float
    high: float
    optional: bool = False


#: The observation's fields in layout order: the three every layout has, then the optional ones.
PARTS: tuple[Part, ...] = (
    Part("action", None, -1.0, 1.0),
    Part("J", 1, 0.0, OBS_CAP),
    Part("terms", len(TERMS), 0.0, OBS_CAP),
    Part("progress", 1, 0.0, 1.0, optional=True),
    Part("topology", "topologies", 0.0, 1.0, optional=True),
    Part("area", "areas", 0.0, 1.0, optional=True),
)
#: Names of the fields a layout may leave out, in layout order.
OPTIONAL_PARTS = tuple(p.name for p in PARTS if p.optional)


def check_part(name: str) -> Part:
    """The field called ``name``.

    Raises:
        ValueError: An unknown name; the message lists the known ones.
    """
    for part in PARTS:
        if part.name == name:
            return part
    raise ValueError(f"observation field must be one of {[p.name for p in PARTS]}, got {name!r}")


@dataclass(frozen=True)
class ObservationLayout:
    """Where each field of the observation sits: the parts of :data:`PARTS` it has, in order.

    Attributes:
        n_actions: Action size of the env (1, 5 per area, 35 per GFM on the 68-bus; one more with mq).
        observe_topology: Whether the one-hot of the topology is appended.
        observe_area: Whether the one-hot of the next event's area is appended.
        observe_progress: Whether the fraction of the episode elapsed is shown (v0-v2).
        topologies: The grid's topology names, in one-hot order (default the 68-bus's).
        areas: The grid's area names, in one-hot order (default the 68-bus's).
    """

    n_actions: int = 1
    observe_topology: bool = False
    observe_area: bool = False
    observe_progress: bool = False
    topologies: tuple[str, ...] = TOPOLOGY_NAMES
    areas: tuple[str, ...] = AREAS

    @classmethod
    def of(cls, n_actions: int = 1, fields: tuple[str, ...] = ()) -> ObservationLayout:
        """The layout with the optional ``fields`` (names from :data:`OPTIONAL_PARTS`).

        Raises:
            ValueError: A name that is no field, or a field every layout has.
        """
        for name in fields:
            if not check_part(name).optional:
                raise ValueError(f"observation field {name!r} is in every layout; the optional ones are "
                                 f"{list(OPTIONAL_PARTS)}")
        return cls(n_actions, **{f"observe_{name}": True for name in fields})

    @functools.cached_property
    def parts(self) -> tuple[tuple[Part, slice], ...]:
        """The fields this layout has, each with its slice, in order."""
        out, start = [], 0
        for part in PARTS:
            if part.optional and not getattr(self, f"observe_{part.name}"):
                continue
            size = (self.n_actions if part.size is None else len(getattr(self, part.size))
                    if isinstance(part.size, str) else part.size)
            out.append((part, slice(start, start + size)))
            start += size
        return tuple(out)

    def slice_of(self, name: str) -> slice | None:
        """Where the field ``name`` sits (None: this layout leaves it out).

        Raises:
            ValueError: ``name`` is no field of the observation (the message lists them).
        """
        if name not in self._slices:
            check_part(name)
        return self._slices.get(name)

    @functools.cached_property
    def _slices(self) -> dict[str, slice]:
        return {part.name: sl for part, sl in self.parts}

    @property
    def action(self) -> slice:
        return self.slice_of("action")

    @property
    def J(self) -> slice:
        return self.slice_of("J")

    @property
    def terms(self) -> slice:
        return self.slice_of("terms")

    @property
    def progress(self) -> slice | None:
        return self.slice_of("progress")

    @property
    def topology(self) -> slice | None:
        return self.slice_of("topology")

    @property
    def area(self) -> slice | None:
        return self.slice_of("area")

    @property
    def size(self) -> int:
        return self.parts[-1][1].stop

    @classmethod
    def candidates(cls, obs_dim: int, n_actions: int = 1, topologies: tuple[str, ...] = TOPOLOGY_NAMES,
                   areas: tuple[str, ...] = AREAS) -> list[ObservationLayout]:
        """Every layout of ``obs_dim`` values for ``n_actions`` on a grid with these
        topologies and areas (newest versions' first)."""
        layouts = [cls(n_actions, topo, area, progress, tuple(topologies), tuple(areas)) for progress in (False, True)
                   for area in (False, True) for topo in (False, True)]
        return [layout for layout in layouts if layout.size == obs_dim]

    @classmethod
    def infer(cls, obs_dim: int, n_actions: int = 1, needs: tuple[str, ...] = ()) -> ObservationLayout:
        """The layout of an observation of ``obs_dim`` values, for a reader of the fields ``needs``.

        ``action``, ``J`` and ``terms`` sit at the same place in every layout; a reader that
        needs an optional field (``"progress"``, ``"topology"``, ``"area"``) gets the one
        layout of that size that has it.

        Raises:
            ValueError: ``obs_dim`` fits no layout for ``n_actions``, or several that place
                a needed field differently (pass the layout itself then).
        """
        for name in needs:
            check_part(name)
        found = [c for c in cls.candidates(obs_dim, n_actions) if all(c.slice_of(f) is not None for f in needs)]
        if not found:
            sizes = sorted({c.size for p in (False, True) for a in (False, True) for t in (False, True)
                            for c in [cls(n_actions, t, a, p)]})
            hint = "; make the env with " + ", ".join(f"observe_{f}=True" for f in needs) if needs else ""
            raise ValueError(f"observation of {obs_dim} values fits no DroopTuning layout with n_actions={n_actions}"
                             + (f" that has {list(needs)}" if needs else "") + f" (sizes: {sizes}){hint}")
        if any(c.slice_of(f) != found[0].slice_of(f) for c in found for f in needs):
            raise ValueError(f"observation of {obs_dim} values fits several layouts that place {list(needs)} "
                             f"differently ({found}); give the layout (gfm_env.env.layout_of(config))")
        return found[0]

    def space(self) -> spaces.Box:
        """The observation space: finite float32 bounds per field (:data:`PARTS`)."""
        low = np.zeros(self.size, dtype=np.float32)
        high = np.zeros(self.size, dtype=np.float32)
        for part, sl in self.parts:
            low[sl], high[sl] = part.low, part.high
        return spaces.Box(low, high, dtype=np.float32)

    def pack(self, action: np.ndarray, J: float, terms: np.ndarray, progress: float, topology: str,
             area: str | None = None) -> np.ndarray:
        """One observation from its fields (J unscaled [-], scaled here by the fixed
        :data:`gfm_env.paper.J_REFERENCE`; terms already normalised; ``progress`` is left
        out unless the layout shows it)."""
        out = np.zeros(self.size, dtype=np.float32)
        out[self.action] = action
        out[self.J] = min(J / J_REFERENCE, OBS_CAP)
        out[self.terms] = np.minimum(terms, OBS_CAP)
        if self.progress is not None:
            out[self.progress] = min(progress, 1.0)
        if self.topology is not None:
            out[self.topology] = [float(t == topology) for t in self.topologies]
        if self.area is not None:
            out[self.area] = [float(a == area) for a in self.areas]
        return out

    def unpack(self, obs: np.ndarray) -> Observation:
        """Split a batch of observations (n, size), or one observation, into named fields."""
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        if obs.shape[1] != self.size:
            raise ValueError(f"observation must have {self.size} values for {self}, got {obs.shape[1]}")
        return Observation(
            action=obs[:, self.action], J=obs[:, self.J.start] * J_REFERENCE, terms=obs[:, self.terms],
            progress=obs[:, self.progress.start] if self.progress is not None else None,
            topology=np.argmax(obs[:, self.topology], axis=1) if self.topology is not None else None,
            area=np.argmax(obs[:, self.area], axis=1) if self.area is not None else None,
        )
