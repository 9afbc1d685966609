"""gfm_env: grid-forming droop tuning on the IEEE 68-bus system, as Gymnasium environments.

Importing the package registers the environments (idempotently):

- ``gfm_env/DroopTuning-v0``: topology S1, the paper's repeatable load pulse.
- ``gfm_env/DroopTuningSwitching-v0``: the paper's topology schedules (``case=1|2|3``).
- ``gfm_env/DroopTuningRandom-v0``: random topologies and random events.
- ``gfm_env/DroopTuningMIMO-v0``: one droop gain per GFM (35 actions), S1, paper event.

Each task also has ``-v1``, ``-v2`` and ``-v3`` ids. v1: the same dynamics, with an
unstable event always charged more than any stable one (``penalty="capped"``). v2: v1's
penalty on the recalibrated model (``ModelConfig()``: a one-cycle moving-average P
measurement, so the paper's Fig. 5 oscillation appears at mp = 0.0235;
docs/calibration.md). v3, the current version: v2 without the episode's progress in the
observation (in the paper cases it told a policy when the fixed topology switch comes).
The v0 and v1 ids run the model they were published with (``preset("v1")``), v0 with the
original constant penalty, so results made with them stay reproducible.
:class:`gfm_env.config.EnvConfig`'s defaults are the newest version; :data:`VERSIONS`
holds each older one as overrides.

Spatial droop (registered from v1 on): random topologies and random
events confined to one area of the system, the area drawn before each event
(``event_area="random"``; ``observe_area=True`` shows it to contextual policies):

- ``gfm_env/DroopTuningLocal-v1``: one common gain (the baseline of the other two).
- ``gfm_env/DroopTuningZonal-v1``: one gain per area (5 actions, :data:`gfm_env.areas.AREAS`).
- ``gfm_env/DroopTuningPQ-v1``: the common gain and the common Q-V droop ``mq`` (2 actions).

Each has a ``vector_entry_point`` that steps all copies in one batched simulation:
``gym.make_vec(id, num_envs=64, vectorization_mode="vector_entry_point")``. The episode
length has one source, the env argument ``n_events`` (default 60): no
``max_episode_steps`` is registered, so ``gym.make(id, n_events=100)`` runs 100 events.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

import gymnasium as gym

try:  # the one place the version is set is pyproject.toml
    __version__ = version("gfm_env")
except PackageNotFoundError:  # pragma: no cover - run from a tree that was never installed
    __version__ = "0+unknown"

_TASKS = {
    "DroopTuning": {},
    "DroopTuningSwitching": {"schedule": "case", "case": 1},
    "DroopTuningRandom": {"schedule": "random", "disturbance": "random"},
    "DroopTuningMIMO": {"action": "per_gfm"},
    "DroopTuningLocal": {"schedule": "random", "disturbance": "random", "event_area": "random"},
    "DroopTuningZonal": {"schedule": "random", "disturbance": "random", "event_area": "random", "action": "zonal"},
    "DroopTuningPQ": {"schedule": "random", "disturbance": "random", "event_area": "random", "tune_mq": True},
}
#: Each version as overrides of :class:`gfm_env.config.EnvConfig`'s defaults, which are the
#: newest version's (see the Version History of :class:`gfm_env.env.DroopTuningEnv`).
VERSIONS: dict[int, dict[str, object]] = {
    0: {"model": "v1", "penalty": "constant", "observe_progress": True},
    1: {"model": "v1", "observe_progress": True},
    2: {"observe_progress": True},
    3: {},
}
#: The newest version: what the README, the benchmark and the reproduction use.
LATEST = max(VERSIONS)
#: The first version of a task added after v0 (it has no older ids).
_SINCE = {"DroopTuningLocal": 1, "DroopTuningZonal": 1, "DroopTuningPQ": 1}
#: Every registered id and its keyword arguments.
ENV_IDS = {f"gfm_env/{task}-v{v}": {**kwargs, **changes}
           for v, changes in VERSIONS.items() for task, kwargs in _TASKS.items() if v >= _SINCE.get(task, 0)}


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` that is not registered yet."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="gfm_env.env:DroopTuningEnv",
            vector_entry_point="gfm_env.env:DroopTuningVectorEnv",
            max_episode_steps=None,  # the env truncates at its own n_events
            kwargs=dict(kwargs),
        )


register_envs()
