"""The hand-written tuners of the benchmark: their cold settings, their search spaces, and how a
search scores one of their configurations on training events.

Every tuner is an :class:`agents.base.Agent` class made from keyword arguments. Its
*cold* configuration is what it does untuned (the paper's Algorithm 1 for relay ESC:
start at 90 % of the range, step K = 10 % of it); its *search space* is what the
benchmark's search (:mod:`gfm_env.experiments.hpsearch`) draws from, with the same
budget the SB3 algorithms get: the starting gain ``x0`` and the step (relay ESC's K, the
adaptive relay's first K, the perturbation ESC's dither amplitude and integrator gain) and,
for Bayesian optimisation, its exploration weight, window and kernel.

A configuration is scored on training episodes of the training env (the random-mode
events of ``DroopTuningRandom-v3``, lanes seeded from :data:`TRAIN_SEED0`, the stream the
SB3 runs train on), never on an evaluation list: its mean ΣJ per 60-event episode.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gfm_env.experiments.hpsearch import Space
from gfm_env.paper import MP_RANGE

#: Seed of the first training episode (training events are lanes seeded from here; the
#: benchmark's evaluation lists start at 1000, SB3's own evaluations at 10,000, the RL
#: search's validation episodes at 20,000).
TRAIN_SEED0 = 0


@dataclass(frozen=True)
class TunerSpec:
    """A hand-written tuner: its class, its cold arguments and its search space.

    Attributes:
        factory: ``"module:Class"`` of an :class:`agents.base.Agent`.
        cold: Arguments of the untuned tuner (the paper's or the library's defaults).
        space: What the search draws (:data:`gfm_env.experiments.hpsearch.Space`).
    """

    factory: str
    cold: dict[str, Any] = field(default_factory=dict)
    space: Space = field(default_factory=dict)

    def make(self, **kwargs: Any) -> Any:
        return load_class(self.factory)(**kwargs)


_LO, _HI = MP_RANGE
#: The hand-written tuners, by their table names.
TUNERS: dict[str, TunerSpec] = {
    "relay_esc": TunerSpec("agents.esc:RelayESC", {},
                           {"x0": ("uniform", _LO, _HI), "step_fraction": ("loguniform", 0.01, 0.2)}),
    "adaptive_relay_esc": TunerSpec("agents.esc:AdaptiveRelayESC", {},
                                    {"x0": ("uniform", _LO, _HI), "step_fraction": ("loguniform", 0.01, 0.2)}),
    "perturbation_esc": TunerSpec("agents.esc:PerturbationESC", {},
                                  {"x0": ("uniform", _LO, _HI), "amplitude": ("loguniform", 0.01, 0.3),
                                   "gain": ("loguniform", 1e-3, 0.1)}),
    "bayes_opt": TunerSpec("agents.bo:BayesianGain", {},
                           {"x0": ("uniform", _LO, _HI), "kappa": ("loguniform", 0.05, 3.0),
                            "window": ("int", 5, 40), "length_scale": ("loguniform", 0.1, 2.0),
                            "noise": ("loguniform", 0.01, 1.0)}),
}


def load_class(spec: str) -> Callable[..., Any]:
    """The object ``"package.module:Name"`` names.

    Raises:
        ValueError: ``spec`` is not ``module:Name``, or the module or the name does not exist.
    """
    import importlib

    module, sep, name = spec.partition(":")
    if not sep or not module or not name:
        raise ValueError(f"a tuner is given as 'module:Class', got {spec!r}")
    try:
        obj = importlib.import_module(module)
    except ImportError as err:
        raise ValueError(f"tuner {spec!r}: module {module!r} does not import ({err})") from None
    for part in name.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"tuner {spec!r}: {module!r} has no {name!r}")
        obj = getattr(obj, part)
    return obj


def check_tuners(names: tuple[str, ...]) -> None:
    """Raise ValueError naming the known tuners unless every one of ``names`` is one."""
    unknown = sorted(set(names) - set(TUNERS))
    if unknown:
        raise ValueError(f"unknown tuner(s) {unknown}; the hand-written tuners are {sorted(TUNERS)}")


def training_cost(task: tuple[str, dict[str, Any], int, int, str, int, dict[str, Any]]) -> float:
    """Mean ΣJ per episode of a hand-written tuner on training episodes (a search's round task).

    ``task``: (tuner name, configuration, first episode, episodes, env id, events per
    episode, env overrides). Episode k is the first episode of the training lane seeded
    ``TRAIN_SEED0 + k``; all of them run in one batched vector env.
    """
    from gfm_env.experiments.rollouts import run_policies

    name, config, first, count, env_id, n_events, overrides = task
    agent = TUNERS[name].make(**config)
    seeds = list(range(TRAIN_SEED0 + first, TRAIN_SEED0 + first + count))
    trace = run_policies({"t": agent}, env_id, seeds, n_events, **overrides)["t"]
    return float(trace.J.sum(axis=1).mean())


def round_task(task: tuple[tuple[int, dict[str, Any], int, int, int], str, str, int, dict[str, Any], int]) -> float:
    """A successive-halving round of a hand-written tuner: its mean ΣJ per episode on the
    round's new training episodes (the search averages the rounds, weighted by events).

    ``task``: ((trial, configuration, events before, events after, replicate), tuner name,
    env id, events per episode, env overrides, episodes per replicate). The episodes of a
    round follow the previous rounds' (episode index = events seen / n_events), so a
    survivor is scored on ever more of the same training stream, never twice on an episode;
    replicate r takes the r-th block of ``episodes per replicate`` training episodes, so
    the replicates are disjoint.
    """
    (trial, config, before, after, replicate), name, env_id, n_events, overrides, block = task
    first, last = before // n_events, max(after // n_events, before // n_events + 1)
    return training_cost((name, config, replicate * block + first, last - first, env_id, n_events, overrides))


def tuned(name: str, config: dict[str, Any]) -> Any:
    """The tuner ``name`` with the configuration a search found."""
    return TUNERS[name].make(**config)


def cold(name: str) -> Any:
    """The tuner ``name`` untuned."""
    return TUNERS[name].make(**TUNERS[name].cold)


def as_plain(config: dict[str, Any]) -> dict[str, Any]:
    """A configuration with numpy scalars as Python numbers (for JSON)."""
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in config.items()}
