"""Gymnasium environments: one step is one disturbance event, reward is minus the cost.

:class:`DroopTuningEnv` is a thin adapter over :func:`gfm_env.evaluate.score`;
:class:`DroopTuningVectorEnv` steps N of them in one batched simulation (per topology).
Both share :class:`_Episodes`, which keeps the per-environment state (random generator,
event counter, topology, last gain and cost) for a batch of environments.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from gfm_env.actions import action_kind
from gfm_env.config import EnvConfig, make_config
from gfm_env.evaluate import charged_cost, event_references, reference_terms, score
from gfm_env.metrics import TERMS
from gfm_env.observation import OBS_CAP, TOPOLOGY_NAMES, ObservationLayout
from gfm_env.scenarios import Disturbance, default_disturbance
from gfm_env.simulator import get_system

__all__ = ["DroopTuningEnv", "DroopTuningVectorEnv", "EnvConfig", "PlannedEvent", "make_config", "observation_space",
           "OBS_CAP", "TOPOLOGY_NAMES", "event_plan"]


def observation_space(cfg: EnvConfig) -> spaces.Box:
    """The observation space of an env with configuration ``cfg``."""
    return layout_of(cfg).space()


def layout_of(cfg: EnvConfig) -> ObservationLayout:
    """The observation layout of an env with configuration ``cfg`` (its grid's topologies and areas)."""
    grid = cfg.the_grid
    return ObservationLayout(cfg.n_actions, cfg.observe_topology, cfg.observe_area, cfg.observe_progress,
                             grid.topology_names, grid.areas)


def check_model(cfg: EnvConfig) -> None:
    """Build the system of ``cfg``'s first topology now, so a model whose power flow or
    initialisation fails (GFMs rated far above their bus, a dispatch the voltage loop
    cannot reach) is refused when the env is made, naming ``model``, not at the first step.

    Raises:
        ValueError: The model has no equilibrium in that topology.
    """
    from gfm_env.network import PowerFlowError

    try:
        get_system(cfg.topology if cfg.schedule == "fixed" else cfg.the_grid.topology_names[0], cfg.model, cfg.grid)
    except (PowerFlowError, ValueError) as err:
        raise ValueError(f"model: no equilibrium with these settings ({err})") from None


def gains_of(cfg: EnvConfig, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """The droop gains and the Q-V droop an env with ``cfg`` applies for actions (B, n_actions).

    Actions are clipped to [-1, 1] and mapped by the env's action kind
    (:func:`gfm_env.actions.action_kind`). Returns ``mp``: (B,) for a common gain, (B, n_gfm)
    per GFM or per area (each GFM takes its area's gain); and ``mq`` (B,) or None.
    """
    settings = action_kind(cfg).settings(actions)
    return settings.mp, settings.overrides.get("mq")


@dataclass(frozen=True)
class PlannedEvent:
    """One step's event of a seeded episode: where it happens and how it is normalised."""

    topology: str
    disturbance: Disturbance
    refs: dict[str, float]
    ref_fallback: bool
    area: str | None = None


def event_plan(cfg: EnvConfig, seed: int, n_events: int | None = None) -> list[PlannedEvent]:
    """The events an env with ``cfg`` reset with ``seed`` steps through, without simulating them.

    Events and topology switches depend on the seed alone, never on the actions, so every
    agent run on that seed meets exactly these events (what the per-event oracle of
    :mod:`gfm_env.experiments.oracle` is computed for). The references take one batched simulation per
    topology under ``normalise="event"``.
    """
    ep = _Episodes(cfg, 1)
    ep.reset(0, gym.utils.seeding.np_random(int(seed))[0])
    drawn, areas = [], []
    for _ in range(cfg.n_events if n_events is None else n_events):
        areas.append(ep.area[0])
        drawn.append(ep.draw(0))
        ep.advance(0)
    plan: list[PlannedEvent | None] = [None] * len(drawn)
    for topology in dict.fromkeys(t for t, _ in drawn):
        idx = [k for k, (t, _) in enumerate(drawn) if t == topology]
        refs, fallback = ep.references(topology, [drawn[k][1] for k in idx])
        for k, ref, fb in zip(idx, refs, fallback):
            plan[k] = PlannedEvent(topology, drawn[k][1], ref, bool(fb), areas[k])
    return plan  # type: ignore[return-value]


class _Episodes:
    """Per-environment episode state for a batch of N environments, stepped together."""

    def __init__(self, cfg: EnvConfig, n: int):
        self.cfg, self.n = cfg, n
        self.rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(n)]
        self.k = np.zeros(n, dtype=np.int64)
        self.topology = [cfg.topology] * n
        self.area: list[str | None] = [None] * n
        self.action = np.zeros((n, cfg.n_actions))
        self.J = np.zeros(n)
        self.norm = np.zeros((n, len(TERMS)))
        self.history: list[list[float]] = [[] for _ in range(n)]
        self.last_score = None
        self.limit = cfg.n_events
        self.layout = layout_of(cfg)
        self.kind = action_kind(cfg)
        self.grid = cfg.the_grid

    # -- topology and events ---------------------------------------------------------
    def _topology_for_event(self, i: int) -> str:
        """Topology of event ``k[i]``, decided before it so the observation can show it."""
        cfg = self.cfg
        if cfg.schedule == "fixed":
            return cfg.topology
        if cfg.schedule == "case":
            return self.grid.schedule(cfg.case, max(cfg.n_events, int(self.k[i]) + 1))[self.k[i]]
        rng = self.rngs[i]
        if self.k[i] > 0 and rng.random() < cfg.switch_probability:
            others = [t for t in self.grid.topology_names if t != self.topology[i]]
            return others[int(rng.integers(len(others)))]
        return self.topology[i]

    def _area_for_event(self, i: int) -> str | None:
        """Area of env ``i``'s next event (localised events), decided before it like the topology."""
        area = self.cfg.event_area
        if area == "random":
            return self.grid.areas[int(self.rngs[i].integers(len(self.grid.areas)))]
        return area

    def _event(self, i: int, topology: str) -> Disturbance:
        if self.cfg.disturbance == "paper":
            return default_disturbance()
        return self.cfg.sampler.sample(self.rngs[i], topology, self.area[i], self.grid)

    def draw(self, i: int) -> tuple[str, Disturbance]:
        """The topology and event of env ``i``'s next step (consumes its generator)."""
        return self.topology[i], self._event(i, self.topology[i])

    def advance(self, i: int) -> None:
        """Count env ``i``'s event and decide the topology (and area) of its next one."""
        self.k[i] += 1
        self.topology[i] = self._topology_for_event(i)
        self.area[i] = self._area_for_event(i)

    def references(self, topology: str, events: list[Disturbance]) -> tuple[list[dict[str, float]], np.ndarray]:
        """Reference terms of each event, and where event normalisation fell back."""
        cfg = self.cfg
        if cfg.normalise == "event":
            return event_references(get_system(topology, cfg.model, cfg.grid), events, cfg.cost, cfg.t_end)
        ref = reference_terms(topology, cfg.model, default_disturbance(), cfg.cost, cfg.t_end, grid=cfg.grid)
        return [ref] * len(events), np.zeros(len(events), dtype=bool)

    # -- the two verbs -----------------------------------------------------------------
    def reset(self, i: int, rng: np.random.Generator) -> None:
        self.rngs[i] = rng
        self.k[i] = 0
        if self.cfg.schedule == "random":
            names = self.grid.topology_names
            self.topology[i] = names[int(rng.integers(len(names)))]
        elif self.cfg.schedule == "case":
            self.topology[i] = self.grid.cases[self.cfg.case][0][1]
        else:
            self.topology[i] = self.cfg.topology
        self.area[i] = self._area_for_event(i)
        self.action[i] = 0.0
        self.J[i] = 0.0
        self.norm[i] = 0.0
        self.history[i] = []

    def step(self, rows: np.ndarray, actions: np.ndarray) -> list[dict[str, Any]]:
        """Simulate one event for each env in ``rows`` (one batched call per topology)."""
        cfg = self.cfg
        clipped = np.any((actions < -1.0) | (actions > 1.0), axis=1)
        a = np.clip(actions, -1.0, 1.0)
        settings = self.kind.settings(a)
        mp = settings.mp
        areas = [self.area[i] for i in rows]
        plan = [(r, i, *self.draw(i)) for r, i in enumerate(rows)]
        infos: list[dict[str, Any]] = [{} for _ in rows]
        for topology in dict.fromkeys(p[2] for p in plan):
            group = [p for p in plan if p[2] == topology]
            gains = np.array([mp[r] for r, *_ in group])
            extra = {name: np.array([v[r] for r, *_ in group]) for name, v in settings.overrides.items()}
            events = [p[3] for p in group]
            refs, fallback = self.references(topology, events)
            sc = score(get_system(topology, cfg.model, cfg.grid), events, gains, spec=cfg.cost, t_end=cfg.t_end,
                       refs=refs, **({"gfm": extra} if extra else {}))
            charged = charged_cost(sc, cfg.cost.weights, cfg.penalty, cfg.unstable_penalty)
            self.last_score = sc
            for g, (r, i, _, ev) in enumerate(group):
                stable = bool(sc.stable[g])
                J = float(charged[g])
                self.J[i] = J
                self.norm[i] = [float(sc.normalised[k][g]) if stable else OBS_CAP for k in TERMS]
                self.action[i] = a[r]
                self.history[i].append(float(np.mean(mp[r])))
                infos[r] = {
                    "J": J, "mp": float(np.mean(mp[r])), "topology": topology, "disturbance": ev.name,
                    "stable": stable, "action_clipped": bool(clipped[r]), "event": int(self.k[i]),
                    "ref_fallback": bool(fallback[g]),
                    **{k: float(sc.raw[k][g]) for k in TERMS},
                    **{f"{k}_norm": float(sc.normalised[k][g]) for k in TERMS},
                    **{k: float(sc.raw[k][g]) for k in ("nadir_hz", "rocof_hz_s", "settling_time")},
                }
                infos[r].update(self.kind.info(a, settings, r))
                if cfg.event_area is not None:
                    infos[r]["area"] = areas[r]
        for i in rows:
            self.advance(i)  # the next event's topology, shown in the observation
        return infos

    def state(self) -> dict[str, Any]:
        """Every lane's episode state (generators included), for :meth:`restore`: what a
        training run saves with a checkpoint so that its resume continues the same events."""
        return {"rngs": [rng.bit_generator.state for rng in self.rngs], "k": self.k.copy(),
                "topology": list(self.topology), "area": list(self.area), "action": self.action.copy(),
                "J": self.J.copy(), "norm": self.norm.copy(), "history": [list(h) for h in self.history],
                "limit": self.limit}

    def restore(self, state: dict[str, Any]) -> None:
        """Set the lanes to a :meth:`state` (of as many lanes).

        Raises:
            ValueError: The state holds another number of lanes.
        """
        if len(state["rngs"]) != self.n:
            raise ValueError(f"the saved episode state has {len(state['rngs'])} lanes, this env {self.n}")
        for rng, bits in zip(self.rngs, state["rngs"]):
            rng.bit_generator.state = bits
        self.k[:] = state["k"]
        self.topology, self.area = list(state["topology"]), list(state["area"])
        self.action[:], self.J[:], self.norm[:] = state["action"], state["J"], state["norm"]
        self.history, self.limit = [list(h) for h in state["history"]], state["limit"]

    def observation(self, i: int) -> np.ndarray:
        return self.layout.pack(self.action[i], self.J[i], self.norm[i], self.k[i] / self.cfg.n_events,
                                self.topology[i], self.area[i])

    def done(self, i: int, info: dict[str, Any]) -> tuple[bool, bool]:
        terminated = bool(self.cfg.terminate_on_instability and not info["stable"])
        truncated = bool(self.k[i] >= self.limit) and not terminated
        return terminated, truncated


def _check_actions(action: Any, n: int, n_actions: int) -> np.ndarray:
    a = np.asarray(action, dtype=float)
    if a.size != n * n_actions:
        raise ValueError(f"action must have shape ({n_actions},) per environment, got shape {a.shape}")
    a = a.reshape(n, n_actions)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action must be finite (in [-1, 1]), got {a.ravel()[:5]}")
    return a


class DroopTuningEnv(gym.Env):
    """Tune the P-f droop gain of the 35 GFMs of the IEEE 68-bus system, one event per step.

    ## Description

    The system of Kwon et al. (IEEE 68-bus, 16 classical SGs, 35 REGFM_A1 droop GFMs, one
    per load bus). Each step applies the droop gain the action sets and simulates one
    disturbance event (by default the paper's "completed load change": +10 % load from
    t = 0+ to 5 s) from equilibrium in the current topology over a 10-s window; the
    reward is minus the paper's multi-objective cost J. The task is to keep the gain at
    the cost-optimal value while the topology changes (paper cases 1-3) or events vary.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``, mapped linearly onto ``mp_range`` (default 0.003-0.022
    pu); with ``action="per_gfm"`` ``Box(-1, 1, (35,))``, one gain per GFM (load-bus
    order); with ``action="zonal"`` ``Box(-1, 1, (5,))``, one gain per area
    (:data:`gfm_env.areas.AREAS`), shared by the area's GFMs (``per_gfm=True`` and
    ``zonal=True`` still work, with a ``DeprecationWarning``); ``tune_mq=True`` appends one action, the Q-V droop mq of
    every GFM over ``mq_range`` (default 0.01-0.1). Out-of-range actions are clipped
    (``info["action_clipped"]``); non-finite actions or a wrong shape raise ``ValueError``.

    ## Observation Space

    ``Box(float32)``, laid out by :class:`gfm_env.observation.ObservationLayout` (named
    slices; :meth:`~gfm_env.observation.ObservationLayout.unpack` splits a batch): the last
    action (1 or 35 values in [-1, 1]); the last J over :data:`gfm_env.paper.J_REFERENCE`
    (42.0015, the paper weights' sum: the J of the baseline gain 0.0235 with those
    weights; the divisor stays 42.0015 whatever weights ``cost`` sets), clipped to [0, 25];
    the last four normalised terms (E_avg, R_mean, R_max, F_final over their references)
    in [0, 25]; with ``observe_progress=True`` (the v0-v2 ids) the fraction of the episode
    elapsed in [0, 1]; with ``observe_topology=True`` a one-hot of the topology the next
    event happens in (S1-S4), information an operator's SCADA has but the paper's ESC
    does not use; with ``observe_area=True`` a one-hot of the area the next (localised)
    event happens in. After reset everything but the progress is 0 (no event yet), so
    J = 0 marks an episode's first observation.

    ## Rewards

    ``-J`` with ``J = 6 E/E_ref + R_mean/R_mean,ref + 0.0015 R_max/R_max,ref + 35 F/F_ref``
    on the SG centre-of-inertia frequency; references are the paper event's terms at mp =
    0.0235 in the same topology. With ``normalise="event"`` they are the same event's own
    terms at 0.0235, except where that baseline run is unstable or leaves a term at 0:
    such an event is normalised by the scenario references (``info["ref_fallback"]``).

    Unstable events (``penalty``): from the v1 ids on (``penalty="capped"``, the default) each normalised
    term of a stable event counts at most :data:`gfm_env.evaluate.TERM_CAP` = 25 (the
    observation's clip), so a stable event costs at most 25 Σw = 1050.04, and an
    unstable event costs (25 + 1) Σw = 1092.04: always more than any stable event, of any
    size, in any topology. The cap leaves the paper event untouched at every gain of the
    range (its terms stay below 3.6 times the references); it binds only for large random
    events whose terms exceed 25 times the paper event's. In the v0 ids (``penalty="constant"``) an
    unstable event gives ``-unstable_penalty`` (default -100), which large stable random
    events undercut (they cost up to several hundred). ``info`` holds J, the raw
    and normalised terms, the applied gain, the topology, the disturbance, ``stable``,
    ``ref_fallback``, nadir, windowed RoCoF and settling time.

    ## Starting State

    Every event starts from the power-flow equilibrium of the current topology (the
    events are independent, as in the paper's ESC iterations). ``reset`` draws the first
    topology (random schedule) from the env's generator; it does not simulate.

    ## Episode End

    Truncation after ``n_events`` events (default 60, the paper's horizon): the env's own
    time limit, the only one (the ids register no ``max_episode_steps``, so ``gym.make``
    adds no ``TimeLimit`` unless asked). Termination only on an unstable event with
    ``terminate_on_instability=True``.

    ## Arguments

    ``gym.make("gfm_env/DroopTuning-v2", **kwargs)`` with the fields of
    :class:`gfm_env.config.EnvConfig` (schedule, topology, case, disturbance, n_events,
    mp_range, action, tune_mq, mq_range, event_area, observe_area,
    observe_topology, observe_progress, unstable_penalty, penalty, terminate_on_instability,
    switch_probability, normalise, t_end, model, cost, sampler) and
    ``render_mode="rgb_array"``. Arguments are checked at construction: a wrong type is a
    ``TypeError`` and a value out of range a ``ValueError``, each naming the argument.
    ``model`` takes a ``ModelConfig``, a preset name or a dict; ``cost`` and ``sampler``
    their dataclasses or dicts, so an ``EnvSpec`` survives a JSON round trip.

    ## Version History

    - v3: no progress clock in the observation (``observe_progress=False``): in the
      paper cases the fraction of the episode elapsed told a policy exactly when the
      fixed topology switch comes (event 30; 20 and 40 in case 3), a leak no operator's
      tuner has. Everything else as v2. :class:`~gfm_env.config.EnvConfig`'s defaults are
      now this version's (before, they were v2's model with v0's constant penalty, an
      unregistered mix); arguments are range-checked at construction, the cost weights
      included (finite, >= 0, not all 0).
    - v2: the recalibrated model, ``ModelConfig()`` (docs/calibration.md): the measured
      P is a one-cycle moving average (``p_avg_cycles=1``, an 8.33-ms delay), TPf 0.06 s,
      Xe 0.071 and SG inertia x 0.37 (v1: no delay, TPf 0.05 s, Xe 0.08, x 0.3, now
      ``preset("v1")``). mp = 0.0235 now oscillates after the paper's Fig. 5 event, the
      inverter loop loses stability near 0.022, and the cost optima move nearer the
      paper's. Penalty as v1. Every task, the spatial ones included.
    - v1: ``penalty="capped"`` (above): an unstable event always costs more than a
      stable one. Dynamics unchanged; the reward differs from v0 only for unstable events
      and for stable events with a term above 25 times its reference. Later, new tasks
      registered at v1 only: Local, Zonal and PQ (localised events; zonal gains; co-tuned
      mq), with the arguments zonal, tune_mq, mq_range, event_area and observe_area, whose
      defaults leave every earlier configuration unchanged.
    - v0: initial release. Since then, without a change of dynamics or reward for any
      configuration that ran before: strict argument checking at construction, the
      episode length set by ``n_events`` alone, and the ``normalise="event"`` fallback for
      events whose baseline run is unstable (these raised before).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, render_mode: str | None = None, **kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.config = make_config(**kwargs)
        check_model(self.config)
        self.action_space = action_kind(self.config).space()
        self.observation_space = observation_space(self.config)
        self._ep = _Episodes(self.config, 1)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._ep.reset(0, self.np_random)
        return self._ep.observation(0), {"topology": self._ep.topology[0]}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = _check_actions(action, 1, self.config.n_actions)
        info = self._ep.step(np.array([0]), a)[0]
        terminated, truncated = self._ep.done(0, info)
        return self._ep.observation(0), -info["J"], terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from gfm_env.figures import render_event

        sc = self._ep.last_score
        traj = None if sc is None else sc.trajectory
        return render_event(traj, self._ep.history[0], self.config.mp_range)


class DroopTuningVectorEnv(VectorEnv):
    """N :class:`DroopTuningEnv` stepped in one batched simulation per topology.

    Sub-environment i reset with ``seed + i`` behaves exactly as a single env reset with
    that seed, and ``reset(seed=None)`` continues each one's generator, as
    ``SyncVectorEnv`` of single envs does (a sub-environment never seeded draws from OS
    entropy). Autoreset follows Gymnasium's next-step mode: the step after an episode
    ends resets that environment and returns its first observation with reward 0.
    :meth:`get_attr`, :meth:`set_attr` and :meth:`call` answer per sub-environment for the
    attributes of :data:`LANE_ATTRIBUTES`.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, max_episode_steps: int | None = None,
                 **kwargs: Any):
        if not (isinstance(num_envs, (int, np.integer)) and num_envs > 0):
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("DroopTuningVectorEnv does not render; use DroopTuningEnv")
        self.num_envs = int(num_envs)
        self.config = make_config(**kwargs)
        check_model(self.config)
        self.single_action_space = action_kind(self.config).space()
        self.single_observation_space = observation_space(self.config)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self._ep = _Episodes(self.config, self.num_envs)
        # gym.make_vec passes the registered time limit; it truncates like TimeLimit would.
        if max_episode_steps is not None:
            self._ep.limit = min(self._ep.limit, int(max_episode_steps))
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or {self.num_envs} ints, got {len(seeds)}")
        infos: dict[str, Any] = {}
        for i, s in enumerate(seeds):
            # None continues the sub-environment's generator (Gymnasium's Env.reset contract).
            rng = self._ep.rngs[i] if s is None else gym.utils.seeding.np_random(s)[0]
            self._ep.reset(i, rng)
            infos = self._add_info(infos, {"topology": self._ep.topology[i]}, i)
        self._needs_reset[:] = False
        return self._observations(), infos

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = _check_actions(actions, self.num_envs, self.config.n_actions)
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(self._needs_reset):
            self._ep.reset(i, self._ep.rngs[i])
        rows = np.flatnonzero(~self._needs_reset)
        if len(rows):
            for i, info in zip(rows, self._ep.step(rows, a[rows])):
                rewards[i] = -info["J"]
                terminated[i], truncated[i] = self._ep.done(i, info)
                infos = self._add_info(infos, info, i)
        self._needs_reset = terminated | truncated
        return self._observations(), rewards, terminated, truncated, infos

    def reset_done(self) -> np.ndarray:
        """Reset now every environment whose episode just ended (same-step autoreset, as
        Stable-Baselines3 expects) and return all observations."""
        for i in np.flatnonzero(self._needs_reset):
            self._ep.reset(i, self._ep.rngs[i])
        self._needs_reset[:] = False
        return self._observations()

    def _observations(self) -> np.ndarray:
        return np.stack([self._ep.observation(i) for i in range(self.num_envs)])

    def get_state(self) -> dict[str, Any]:
        """Everything the next steps depend on: each sub-environment's generator, event
        counter, topology and last action and cost, and which ones wait for a reset."""
        return {"episodes": self._ep.state(), "needs_reset": self._needs_reset.copy()}

    def set_state(self, state: dict[str, Any]) -> None:
        """Continue from a :meth:`get_state` (of an env with as many sub-environments): the
        same actions then give the same events, observations and rewards."""
        self._ep.restore(state["episodes"])
        self._needs_reset = np.array(state["needs_reset"], dtype=bool)

    # -- per-environment attributes, as SyncVectorEnv gives them -----------------------------
    def _lane_attr(self, i: int, name: str) -> Any:
        if name not in LANE_ATTRIBUTES:
            raise AttributeError(f"the batched DroopTuning vector env gives {list(LANE_ATTRIBUTES)} per "
                                 f"environment, not {name!r}")
        if name == "np_random":
            return self._ep.rngs[i]
        if name == "topology":
            return self._ep.topology[i]
        if name == "action_space":
            return self.single_action_space
        if name == "observation_space":
            return self.single_observation_space
        if name == "metadata":
            return DroopTuningEnv.metadata
        if name == "render":
            return lambda: None  # a sub-environment without a render mode renders nothing
        return getattr(self, name)  # config, render_mode, spec: shared by every sub-environment

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """The attribute ``name`` of every sub-environment (:data:`LANE_ATTRIBUTES`)."""
        return tuple(self._lane_attr(i, name) for i in range(self.num_envs))

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Call the method ``name`` of every sub-environment (or get the attribute, as
        ``SyncVectorEnv.call`` does for a non-callable)."""
        values = self.get_attr(name)
        return tuple(v(*args, **kwargs) if callable(v) else v for v in values)

    def set_attr(self, name: str, values: Any) -> None:
        """Set ``np_random`` per sub-environment (a list of generators, or one for all).

        Raises:
            AttributeError: Any other name (the rest is shared configuration).
            ValueError: A list of the wrong length.
        """
        if name != "np_random":
            raise AttributeError(f"the batched DroopTuning vector env sets only 'np_random' per environment, "
                                 f"not {name!r}")
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(f"values must be one per environment ({self.num_envs}), got {len(values)}")
        for i, rng in enumerate(values):
            if not isinstance(rng, np.random.Generator):
                raise TypeError(f"np_random must be a numpy Generator, got {type(rng).__name__}")
            self._ep.rngs[i] = rng


#: The attributes :meth:`DroopTuningVectorEnv.get_attr` gives per sub-environment.
LANE_ATTRIBUTES = ("np_random", "topology", "config", "action_space", "observation_space", "metadata",
                   "render_mode", "spec", "render")
