"""Probe every env id and every ``gfm-env`` subcommand with bad input, and count how each is met.

Each probe is one bad value of one argument (a field of :class:`gfm_env.config.EnvConfig`,
nested ones included, on every registered id; or one flag of one subcommand). Outcomes:

- ``clear``: refused at once (``gym.make`` raises ``ValueError``/``TypeError``; the command
  exits with status 2), with a message that names the argument;
- ``unclear``: refused at once, but the message does not name the argument, or with
  another exception (a traceback);
- ``late``: accepted at ``gym.make`` and refused only at the first ``reset``/``step``;
- ``accepted``: nothing refused it (for a command: it ran, or was still running after
  the probe's timeout);
- ``documented``: accepted, and listed in :data:`DOCUMENTED` with the reason it is not
  an error.

Writes ``results/probe_bad_input.json`` (every probe and its outcome) and prints the
counts. Usage::

    python scripts/probe_bad_input.py [--no-cli] [--ids gfm_env/DroopTuning-v3 ...]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import signal
import subprocess
import sys
import tempfile
import warnings
from collections import Counter
from pathlib import Path

import gymnasium as gym
import numpy as np

import gfm_env
from gfm_env.paper import MP_RANGE, WEIGHTS

ROOT = Path(__file__).resolve().parents[1]
NAN, INF = math.nan, math.inf

#: (argument path, bad values). A path "a.b" is the field b of the nested argument a.
ENV_PROBES: list[tuple[str, list]] = [
    ("schedule", ["nope", 1]),
    ("topology", ["S9", 3]),
    ("case", [0, 4, "1", 1.5, True]),
    ("disturbance", ["storm", None]),
    ("n_events", [0, -1, 1.5, True, "60", 10**9]),
    ("mp_range", [MP_RANGE[::-1], (-0.01, MP_RANGE[1]), (NAN, MP_RANGE[1]), (MP_RANGE[0], INF), MP_RANGE[:1],
                  "low-high", (0.0, MP_RANGE[1])]),
    ("per_gfm", ["yes", 1]),
    ("zonal", [1, "no"]),
    ("tune_mq", [1]),
    ("mq_range", [(0.1, 0.01), (0.0, 0.1), (NAN, 0.1), (0.01, INF)]),
    ("event_area", ["MARS", 3]),
    ("observe_area", [1]),
    ("observe_topology", ["true"]),
    ("observe_progress", [1]),
    ("unstable_penalty", [0.0, -1.0, NAN, INF, "100"]),
    ("penalty", ["soft", 1]),
    ("terminate_on_instability", [1, "yes"]),
    ("switch_probability", [-0.1, 1.1, NAN, "0.05"]),
    ("normalise", ["per-event", None]),
    ("t_end", [0.0, 0.4, -10.0, NAN, INF, 1e6, "10"]),
    ("model", ["nope", 3, {"warp": 1}]),
    ("model.inertia_scale", [0.0, -1.0, NAN, INF]),
    ("model.damping_scale", [-1.0, NAN]),
    ("model.gfm.Xe", [0.0, -0.1, NAN, INF]),
    ("model.gfm.TPf", [0.0, -0.01, NAN]),
    ("model.gfm.Imax", [0.0, NAN]),
    ("model.gfm.mq", [-0.05, NAN]),
    ("model.gfm.kiv", [-1.0, NAN]),
    ("model.gfm.Pmax", [NAN, -1.0]),
    ("model.gfm.p_delay", [-0.01, 1.0, NAN]),
    ("model.gfm.p_avg_cycles", [0, 100, 1.5]),
    ("model.sizing.dispatch", [-0.3, NAN, 5.0]),
    ("model.sizing.rating_factor", [0.0, -1.0, NAN, INF]),
    ("cost", ["paper", 3]),
    ("cost.weights", [{"E_avg": 1.0}, {**WEIGHTS, "E_avg": NAN}, {**WEIGHTS, "E_avg": INF}, {**WEIGHTS, "E_avg": -1.0},
                      dict.fromkeys(WEIGHTS, 0.0), {**WEIGHTS, "E_avg": "6"}]),
    ("cost.signal", ["sg"]),
    ("cost.v_inertia", [0.0, -1.0, NAN, INF]),
    ("cost.final_fraction", [0.0, 1.5, -0.2, NAN]),
    ("sampler", ["random", 1]),
    ("sampler.size_range", [(0.2, 0.05), (NAN, 0.2), (-2.0, 0.1)]),
    ("sampler.n_buses_range", [(0, 3), (5, 2), (1, 99)]),
    ("sampler.trip_probability", [-0.1, 2.0, NAN]),
    ("sampler.pulse_probability", [1.5, NAN]),
    ("sampler.t_off", [0.0, -1.0, NAN, INF]),
    ("sampler.trippable", [("99-98",), ("abc",), ("26-",)]),
]

#: Accepted on purpose: (argument path, value) -> why it is not an error.
DOCUMENTED: dict[tuple[str, str], str] = {}

#: (subcommand and flags) for the command-line probes; the flag named in each is the one at fault.
CLI_PROBES: list[tuple[str, list[str]]] = [
    ("--step", ["sweep", "--step", "0"]), ("--step", ["sweep", "--step", "-0.001"]),
    ("--step", ["sweep", "--step", "nan"]), ("--step", ["sweep", "--step", "1"]),
    ("--config", ["sweep", "--config", "nosuch"]), ("--out", ["sweep", "--quick", "--out", "{file}"]),
    ("--jobs", ["sweep", "--jobs", "0"]), ("--executor", ["sweep", "--executor", "dask"]),
    ("--ray-address", ["sweep", "--executor", "ray", "--ray-address", "127.0.0.1:1"]),
    ("--ray-address", ["sweep", "--executor", "ray", "--ray-address", "auto"]),
    ("--ray-address", ["sweep", "--ray-address", "127.0.0.1:6379"]),
    ("--only", ["calibrate", "--only", "nosuch"]), ("--base", ["calibrate", "--base", "nosuch"]),
    ("--grid", ["calibrate", "--grid", "Xe"]), ("--grid", ["calibrate", "--grid", "warp=1,2"]),
    ("--grid", ["calibrate", "--grid", "Xe=a,b"]), ("--step", ["calibrate", "--step", "0"]),
    ("--out", ["calibrate", "--out", "{dir}"]),
    ("--algo", ["train", "--algo", "dqn"]), ("--env", ["train", "--env", "CartPole-v1"]),
    ("--timesteps", ["train", "--timesteps", "0"]), ("--n-envs", ["train", "--n-envs", "0"]),
    ("--n-envs", ["train", "--n-envs", "-2"]), ("--eval-freq", ["train", "--eval-freq", "-1"]),
    ("--out", ["train", "--timesteps", "8", "--out", "{file}"]),
    ("--train-events", ["benchmark", "--train-events", "0"]), ("--train-seeds", ["benchmark", "--train-seeds", "0"]),
    ("--eval-lists", ["benchmark", "--eval-lists", "0"]), ("--jobs", ["benchmark", "--jobs", "0"]),
    ("--algos", ["benchmark", "--algos", "dqn"]), ("--scenarios", ["benchmark", "--scenarios", "case9"]),
    ("--out", ["benchmark", "--quick", "--out", "{file}"]), ("--readme", ["benchmark", "--report", "--out",
                                                                        "{dir}", "--readme", "{missing}"]),
    ("--out", ["benchmark", "--report", "--out", "{missing}"]),
    ("--trials", ["tune", "--trials", "0"]), ("--algo", ["tune", "--algo", "dqn"]),
    ("--env", ["tune", "--env", "nosuch-v0"]), ("--rungs", ["tune", "--rungs", "0"]),
    ("--reduction-factor", ["tune", "--reduction-factor", "1"]), ("--val-lists", ["tune", "--val-lists", "0"]),
    ("--num-cpus", ["tune", "--num-cpus", "0"]), ("--train-events", ["tune", "--train-events", "0"]),
    ("--ray-address", ["tune", "--ray-address", "auto"]),
    ("--repeats", ["bench", "--repeats", "0"]), ("--memory-steps", ["bench", "--memory-steps", "-5"]),
    ("--out", ["bench", "--out", "{dir}"]),
    ("--step", ["scale", "--step", "0"]), ("--repeats", ["scale", "--repeats", "0"]),
    ("--overhead-tasks", ["scale", "--overhead-tasks", "0"]), ("--out", ["scale", "--out", "{dir}"]),
    ("--train-events", ["spatial", "--train-events", "0"]), ("--lists", ["spatial", "--lists", "0"]),
    ("--train-seeds", ["spatial", "--train-seeds", "-1"]), ("--modes", ["spatial", "--modes", "nosuch"]),
    ("--out", ["spatial", "--quick", "--out", "{file}"]), ("--jobs", ["spatial", "--jobs", "0"]),
    ("--out", ["reproduce", "--quick", "--out", "{file}"]), ("--jobs", ["reproduce", "--jobs", "0"]),
    ("--executor", ["reproduce", "--executor", "slurm"]),
]


def _kwargs(path: str, value: object) -> dict:
    head, *rest = path.split(".")
    if not rest:
        return {head: value}
    inner: dict = {}
    node = inner
    for key in rest[:-1]:
        node[key] = {}
        node = node[key]
    node[rest[-1]] = value
    return {head: inner}


def _names(message: str, path: str) -> bool:
    leaf = path.split(".")[-1]
    return leaf in message


class ProbeTimeout(Exception):
    """A probe that ran past its time (a hang, for a bad input)."""


def _alarm(signum: int, frame: object) -> None:
    raise ProbeTimeout


def probe_env(env_id: str, path: str, value: object, timeout: float = 60.0) -> dict:
    """One env probe, under a time limit (a hang is an outcome, not the end of the probe run)."""
    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(int(math.ceil(timeout)))
    try:
        return _probe_env(env_id, path, value)
    except ProbeTimeout:
        return {"outcome": "late", "error": f"still running after {timeout:.0f} s (a hang)"}
    except MemoryError:
        return {"outcome": "late", "error": "MemoryError (the input asked for more memory than the probe allows)"}
    finally:
        signal.alarm(0)


def _probe_env(env_id: str, path: str, value: object) -> dict:
    kwargs = _kwargs(path, value)
    if path.startswith("cost.weights"):
        kwargs = {"cost": {"weights": value}}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = gym.make(env_id, **kwargs)
    except (ValueError, TypeError) as err:
        return {"outcome": "clear" if _names(str(err), path) else "unclear", "error": f"{type(err).__name__}: {err}"}
    except (ProbeTimeout, MemoryError):
        raise
    except Exception as err:  # noqa: BLE001 - anything else is a traceback for the user
        return {"outcome": "unclear", "error": f"{type(err).__name__}: {err}"}
    try:
        env.reset(seed=0)
        _, reward, *_ = env.step(env.action_space.sample())
    except (ProbeTimeout, MemoryError):
        raise
    except Exception as err:  # noqa: BLE001
        return {"outcome": "late", "error": f"{type(err).__name__}: {err}"}
    key = (path, repr(value))
    if key in DOCUMENTED:
        return {"outcome": "documented", "why": DOCUMENTED[key]}
    return {"outcome": "accepted", "reward": float(reward) if np.isfinite(reward) else repr(reward)}


def probe_cli(flag: str, args: list[str], scratch: Path, timeout: float) -> dict:
    file = scratch / "a_file.txt"
    file.write_text("not a folder\n")
    folder = scratch / "a_folder"
    folder.mkdir(exist_ok=True)
    subs = {"{file}": str(file), "{dir}": str(folder), "{missing}": str(scratch / "missing" / "x.md")}
    argv = [subs.get(a, a) for a in args]
    cmd = [sys.executable, "-m", "gfm_env.experiments.cli", *argv]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    try:
        res = subprocess.run(cmd, cwd=scratch, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"outcome": "accepted", "error": f"still running after {timeout:.0f} s"}
    tail = res.stderr.strip().splitlines()[-1] if res.stderr.strip() else ""
    if res.returncode == 0:
        return {"outcome": "accepted", "error": tail}
    if "Traceback" in res.stderr:
        return {"outcome": "unclear", "error": tail}
    return {"outcome": "clear" if flag in res.stderr else "unclear", "error": tail}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ids", nargs="+", default=sorted(gfm_env.ENV_IDS), help="env ids to probe")
    parser.add_argument("--no-cli", action="store_true", help="skip the command-line probes")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds a command may run before it counts "
                        "as having accepted its input")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "probe_bad_input.json")
    args = parser.parse_args()
    unknown = sorted(set(args.ids) - set(gfm_env.ENV_IDS))
    if unknown:
        parser.error(f"--ids: unknown env ids {unknown}")
    if not args.timeout > 0:
        parser.error(f"--timeout must be > 0 s, got {args.timeout}")
    # A bad input may ask for any amount of memory: cap this process (8 GiB) so it is refused, not swapped.
    resource.setrlimit(resource.RLIMIT_AS, (8 << 30, resource.getrlimit(resource.RLIMIT_AS)[1]))
    records = []
    for env_id in args.ids:
        for path, values in ENV_PROBES:
            for value in values:
                records.append({"kind": "env", "id": env_id, "argument": path, "value": repr(value),
                                **probe_env(env_id, path, value, args.timeout)})
    if not args.no_cli:
        with tempfile.TemporaryDirectory() as tmp:
            for flag, argv in CLI_PROBES:
                records.append({"kind": "cli", "argument": flag, "value": " ".join(argv),
                                **probe_cli(flag, argv, Path(tmp), args.timeout)})
    counts = Counter(r["outcome"] for r in records)
    by_kind = {k: dict(Counter(r["outcome"] for r in records if r["kind"] == k)) for k in ("env", "cli")}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"counts": dict(counts), "by_kind": by_kind, "probes": records}, indent=1))
    total = len(records)
    print(f"{total} probes: " + ", ".join(f"{k} {v} ({v / total:.1%})" for k, v in counts.most_common()))
    for kind, c in by_kind.items():
        print(f"  {kind}: {c}")
    seen = set()
    for r in records:
        if r["outcome"] in ("clear", "documented"):
            continue
        key = (r["kind"], r["argument"], r["value"], r["outcome"])
        if key[:3] in seen:
            continue
        seen.add(key[:3])
        print(f"  {r['outcome']:9s} {r['kind']} {r['argument']} = {r['value']}: {r.get('error', r.get('reward', ''))}"[
              :220])
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
