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
                                           (the J of the baseline gain), clipped to [0, OBS_CAP]
``terms``      4 (E_avg, R_mean, R_max,    last normalised cost terms, clipped to [0, OBS_CAP]
               F_final)
``progress``   1                           fraction of the episode elapsed, in [0, 1]
``topology``   4 (S1-S4), optional         one-hot of the topology the *next* event happens in
``area``       5 (NETS ... AREA5),         one-hot of the area the *next* event happens in
               optional                    (localised events, ``observe_area``)
=============  ==========================  =====================================================

After ``reset`` everything but ``progress`` (0) is 0: no event has happened yet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from gfm_env.areas import AREAS
from gfm_env.metrics import TERMS
from gfm_env.paper import J_REFERENCE, TOPOLOGIES

#: Topology names in one-hot order.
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
        progress: Fraction of the episode elapsed, (n,).
        topology: Index into S1-S4 of the next event's topology when observed, else None.
        area: Index into :data:`gfm_env.areas.AREAS` of the next event's area when
            observed, else None.
    """

    action: np.ndarray
    J: np.ndarray
    terms: np.ndarray
    progress: np.ndarray
    topology: np.ndarray | None
    area: np.ndarray | None = None


@dataclass(frozen=True)
class ObservationLayout:
    """Where each field of the observation sits.

    Attributes:
        n_actions: Action size of the env (1, 5 per area, 35 per GFM; one more with mq).
        observe_topology: Whether the one-hot of the topology is appended.
        observe_area: Whether the one-hot of the next event's area is appended.
    """

    n_actions: int = 1
    observe_topology: bool = False
    observe_area: bool = False

    @property
    def action(self) -> slice:
        return slice(0, self.n_actions)

    @property
    def J(self) -> slice:
        return slice(self.n_actions, self.n_actions + 1)

    @property
    def terms(self) -> slice:
        return slice(self.n_actions + 1, self.n_actions + 1 + len(TERMS))

    @property
    def progress(self) -> slice:
        start = self.terms.stop
        return slice(start, start + 1)

    @property
    def topology(self) -> slice | None:
        start = self.progress.stop
        return slice(start, start + len(TOPOLOGY_NAMES)) if self.observe_topology else None

    @property
    def area(self) -> slice | None:
        start = self.progress.stop + (len(TOPOLOGY_NAMES) if self.observe_topology else 0)
        return slice(start, start + len(AREAS)) if self.observe_area else None

    @property
    def size(self) -> int:
        return self.progress.stop + (len(TOPOLOGY_NAMES) if self.observe_topology else 0) + \
            (len(AREAS) if self.observe_area else 0)

    @classmethod
    def infer(cls, obs_dim: int, n_actions: int = 1) -> ObservationLayout:
        """The layout of an observation of ``obs_dim`` values (with or without topology and area).

        Raises:
            ValueError: ``obs_dim`` fits no layout for ``n_actions``.
        """
        layouts = [cls(n_actions, topo, area) for area in (False, True) for topo in (False, True)]
        for layout in layouts:
            if layout.size == obs_dim:
                return layout
        raise ValueError(f"observation of {obs_dim} values fits no DroopTuning layout with n_actions={n_actions} "
                         f"(expected one of {[layout.size for layout in layouts]})")

    def space(self) -> spaces.Box:
        """The observation space: finite float32 bounds per field."""
        low = np.zeros(self.size, dtype=np.float32)
        high = np.full(self.size, OBS_CAP, dtype=np.float32)
        low[self.action] = -1.0
        high[self.action] = 1.0
        high[self.progress] = 1.0
        if self.topology is not None:
            high[self.topology] = 1.0
        if self.area is not None:
            high[self.area] = 1.0
        return spaces.Box(low, high, dtype=np.float32)

    def pack(self, action: np.ndarray, J: float, terms: np.ndarray, progress: float, topology: str,
             area: str | None = None) -> np.ndarray:
        """One observation from its fields (J unscaled; terms already normalised)."""
        out = np.zeros(self.size, dtype=np.float32)
        out[self.action] = action
        out[self.J] = min(J / J_REFERENCE, OBS_CAP)
        out[self.terms] = np.minimum(terms, OBS_CAP)
        out[self.progress] = min(progress, 1.0)
        if self.topology is not None:
            out[self.topology] = [float(t == topology) for t in TOPOLOGY_NAMES]
        if self.area is not None:
            out[self.area] = [float(a == area) for a in AREAS]
        return out

    def unpack(self, obs: np.ndarray) -> Observation:
        """Split a batch of observations (n, size), or one observation, into named fields."""
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        if obs.shape[1] != self.size:
            raise ValueError(f"observation must have {self.size} values for {self}, got {obs.shape[1]}")
        return Observation(
            action=obs[:, self.action], J=obs[:, self.J.start] * J_REFERENCE, terms=obs[:, self.terms],
            progress=obs[:, self.progress.start],
            topology=np.argmax(obs[:, self.topology], axis=1) if self.topology is not None else None,
            area=np.argmax(obs[:, self.area], axis=1) if self.area is not None else None,
        )
