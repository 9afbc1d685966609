"""Score agents on the same seeded event lists (paper cases 1-3 and the random mode).

Every agent runs on a :class:`gfm_env.env.DroopTuningVectorEnv` with one sub-env per
seed; the events and topology switches depend only on the seed, never on the actions, so
all agents see the same events. Regret is measured against :class:`agents.Oracle` (the
best gain of each topology for the paper event) on the same events.

Command line (``gfm-env benchmark`` or ``python scripts/benchmark.py``) writes
``<out>/benchmark.csv`` (agent x scenario x seed), ``benchmark_traces.csv`` (per event),
``benchmark.md`` (medians and IQRs) and ``benchmark_droop_cost.png``::

    gfm-env benchmark [--seeds 10] [--models ppo=results/rl/.../final.zip ...]
    gfm-env benchmark --plot-only
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import Agent
from gfm_env.env import DroopTuningVectorEnv
from gfm_env.evaluate import score
from gfm_env.paper import MP_RANGE, N_EVENTS, REFERENCE_MP, TOPOLOGIES
from gfm_env.simulator import get_system

#: Benchmark scenarios: name -> env kwargs.
SCENARIOS: dict[str, dict[str, Any]] = {
    "case1": {"schedule": "case", "case": 1},
    "case2": {"schedule": "case", "case": 2},
    "case3": {"schedule": "case", "case": 3},
    "random": {"schedule": "random", "disturbance": "random"},
}
METRICS = ("cumulative_regret", "mean_cost", "events_to_2pct", "tracking_lag", "droop_oscillation",
           "unstable_events")


def hand_written_agents() -> dict[str, Agent]:
    """The tuners every benchmark compares, by their table names."""
    from agents.esc import AdaptiveRelayESC, PerturbationESC, RelayESC
    from agents.fixed import FixedGain

    return {"relay_esc": RelayESC(), "adaptive_relay_esc": AdaptiveRelayESC(), "perturbation_esc": PerturbationESC(),
            f"fixed_{REFERENCE_MP}": FixedGain(REFERENCE_MP, mp_range=(MP_RANGE[0], REFERENCE_MP))}


def best_gains(step: float = 0.0005) -> dict[str, float]:
    """Cost-optimal gain of the paper event per topology (a sweep over the paper's range)."""
    gains = np.round(np.arange(MP_RANGE[0], MP_RANGE[1] + 1e-9, step), 6)
    return {t: float(gains[int(np.argmin(score(get_system(t), None, gains).J))]) for t in TOPOLOGIES}


@dataclass
class Trace:
    """Per-event record of one agent on one scenario: arrays (n_seeds, n_events)."""

    mp: np.ndarray
    J: np.ndarray
    stable: np.ndarray
    topology: np.ndarray


Policy = Callable[[np.ndarray, np.ndarray], np.ndarray]


def policy_of(agent: Any) -> Policy:
    """(obs, episode_start) -> actions for a hand-written agent or an SB3 model."""
    def act(obs: np.ndarray, starts: np.ndarray) -> np.ndarray:
        if isinstance(agent, Agent):
            return agent.predict(obs, episode_start=starts)[0]
        return agent.predict(obs, deterministic=True)[0]
    return act


def run(policy: Policy, scenario: str, seeds: int, seed0: int = 1000, n_events: int = N_EVENTS,
        **env_overrides: Any) -> Trace:
    """One episode per seed (``seed0 + i``) of ``scenario``, all seeds in one batched env."""
    venv = DroopTuningVectorEnv(num_envs=seeds, n_events=n_events, **{**SCENARIOS[scenario], **env_overrides})
    obs, _ = venv.reset(seed=seed0)
    starts = np.ones(seeds, bool)
    rec = {k: np.zeros((seeds, n_events)) for k in ("mp", "J", "stable")}
    topo = np.empty((seeds, n_events), dtype=object)
    for t in range(n_events):
        obs, _, _, _, info = venv.step(policy(obs, starts))
        starts[:] = False
        for k in rec:
            rec[k][:, t] = info[k]
        topo[:, t] = info["topology"]
    return Trace(mp=rec["mp"], J=rec["J"], stable=rec["stable"].astype(bool), topology=topo)


def metrics(trace: Trace, oracle: Trace, band: float = 0.02, tail: int = 10) -> list[dict[str, float]]:
    """The benchmark metrics per seed.

    - ``cumulative_regret``: Σ_t (J_t - J*_t) against the oracle on the same events.
    - ``mean_cost``: mean J over the episode.
    - ``events_to_2pct``: first event with J_t <= (1 + band) J*_t (n_events if never).
    - ``tracking_lag``: mean, over topology switches, of events until J is back within the
      band (NaN without a switch).
    - ``droop_oscillation``: mean over topology segments of the peak-to-peak gain over the
      segment's last ``tail`` events [pu].
    - ``unstable_events``: count.
    """
    out = []
    n = trace.J.shape[1]
    for s in range(trace.J.shape[0]):
        J, Js = trace.J[s], oracle.J[s]
        within = J <= (1 + band) * Js
        first = int(np.argmax(within)) if within.any() else n
        topo = trace.topology[s]
        switches = [t for t in range(1, n) if topo[t] != topo[t - 1]]
        lags = []
        for t0 in switches:
            ok = np.flatnonzero(within[t0:])
            lags.append(float(ok[0]) if len(ok) else float(n - t0))
        bounds = [0, *switches, n]
        osc = [np.ptp(trace.mp[s, max(a, b - tail):b]) for a, b in zip(bounds[:-1], bounds[1:])]
        out.append({
            "cumulative_regret": float(np.sum(J - Js)), "mean_cost": float(np.mean(J)),
            "events_to_2pct": float(first), "tracking_lag": float(np.mean(lags)) if lags else float("nan"),
            "droop_oscillation": float(np.mean(osc)), "unstable_events": float(np.sum(~trace.stable[s])),
        })
    return out


def benchmark(agents: dict[str, Any], scenarios: Sequence[str], seeds: int, n_events: int = N_EVENTS,
              best: dict[str, float] | None = None) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Every agent on every scenario; returns (metric rows per seed, per-event trace rows).

    An agent whose ``mp_range`` reaches above the paper's range runs on an env whose range
    reaches as far.
    """
    from agents.fixed import Oracle

    best = best if best is not None else best_gains()
    rows: list[dict[str, Any]] = []
    traces: list[dict[str, Any]] = []
    for scenario in scenarios:
        oracle = run(policy_of(Oracle(best)), scenario, seeds, n_events=n_events, observe_topology=True)
        for name, agent in agents.items():
            hi = getattr(agent, "mp_range", MP_RANGE)[1]
            extra = {"mp_range": (MP_RANGE[0], hi)} if hi != MP_RANGE[1] else {}
            trace = run(policy_of(agent), scenario, seeds, n_events=n_events, **extra)
            rows += [{"agent": name, "scenario": scenario, "seed": 1000 + s, **m}
                     for s, m in enumerate(metrics(trace, oracle))]
            traces += [{"agent": name, "scenario": scenario, "seed": 1000 + s, "event": t, "mp": trace.mp[s, t],
                        "J": trace.J[s, t], "J_oracle": oracle.J[s, t], "mp_oracle": oracle.mp[s, t],
                        "topology": trace.topology[s, t]}
                       for s in range(seeds) for t in range(n_events)]
    return rows, traces


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="gfm-env benchmark", description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--events", type=int, default=N_EVENTS)
    parser.add_argument("--scenarios", nargs="*", default=list(SCENARIOS), choices=list(SCENARIOS))
    parser.add_argument("--models", nargs="*", default=[], help="name=path of SB3 models to include "
                        "(the name starts with the algorithm: ppo, ppo_s1, sac, ...)")
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument("--plot-only", action="store_true")
    args = parser.parse_args(argv)
    from gfm_env.figures import plot_benchmark, write_benchmark_table
    from gfm_env.results import write_csv

    if not args.plot_only:
        from gfm_env.experiments.training import ALGOS

        for flag in ("seeds", "events"):
            if getattr(args, flag) <= 0:
                parser.error(f"--{flag} must be a positive integer, got {getattr(args, flag)}")
        agents = hand_written_agents()
        for spec in args.models:
            name, sep, path = spec.partition("=")
            algo = name.split("_")[0]
            if not sep or algo not in ALGOS:
                parser.error(f"--models takes name=path with a name starting with one of {sorted(ALGOS)}, "
                             f"got {spec!r}")
            agents[name] = ALGOS[algo].load(path, device="cpu")
        best = best_gains()
        rows, traces = benchmark(agents, args.scenarios, args.seeds, args.events, best)
        args.out.mkdir(parents=True, exist_ok=True)
        write_csv(args.out / "benchmark.csv", rows)
        write_csv(args.out / "benchmark_traces.csv", traces)
        (args.out / "benchmark_oracle.json").write_text(json.dumps(best, indent=2))
    write_benchmark_table(args.out / "benchmark.csv", args.out / "benchmark.md")
    plot_benchmark(args.out / "benchmark_traces.csv", args.out)
    print((args.out / "benchmark.md").read_text())
