"""Bring your own tuner: evaluate it on a finished benchmark's frozen lists, beside its rows.

``gfm-env benchmark --add SPEC [SPEC ...] --from benchmarks/v3 --out results/mine`` runs
each tuner on every list of the benchmark in ``--from`` and writes, in ``--out``, that
benchmark's episode rows with the new ones added, the summary and ``benchmark.md``; no
other tuner is retrained or re-evaluated. A SPEC is

- ``package.module:Class``: any class with SB3's ``predict(observation, state,
  episode_start, deterministic)``, made with no arguments (an :class:`agents.base.Agent`
  subclass is told where episodes start; anything else acts deterministically), or
- ``[algo:]path.zip``: a Stable-Baselines3 model (``ppo:``, ``sac:``, ...; without it every
  algorithm is tried). It must take the v3 observation (no progress clock).

The lists are rebuilt from their seeds and checked against ``lists.csv``: the same
topology and disturbance for every event, and references within the cross-machine
tolerance (:data:`gfm_env.provenance.CROSS_MACHINE_RTOL`), so a list that differs is
refused rather than scored against another list's oracle. Every file read is verified
against its seal.
"""

from __future__ import annotations

import logging
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from gfm_env.provenance import CROSS_MACHINE_RTOL, make_stamp, seal, verified
from gfm_env.results import read_csv, read_frame, records, write_csv

logger = logging.getLogger(__name__)

#: The files of a finished benchmark an added tuner is compared with (copied to --out).
SOURCE_FILES = ("lists.csv", "constants.csv", "constants_fit.csv", "oracle.csv", "static_oracle.csv", "tuned.json",
                "episodes.csv", "case_traces.csv", "run.json", "search.csv", "search_check.csv", "training.csv")


def parse_spec(spec: str) -> tuple[str, Any]:
    """(row name, policy) of one ``--add`` value.

    Raises:
        ValueError: Neither an existing ``.zip`` nor ``module:Class`` that imports.
    """
    from gfm_env.experiments.rollouts import ModelRef
    from gfm_env.experiments.training import ALGOS
    from gfm_env.experiments.tuners import load_class

    algo, sep, rest = spec.partition(":")
    if spec.endswith(".zip"):
        algo, path = (algo, rest) if sep and algo in ALGOS else (None, spec)
        if not Path(path).is_file():
            raise ValueError(f"{spec!r}: no such SB3 model file {path}")
        return f"added:{Path(path).stem}", ModelRef(algo, str(Path(path).resolve()))
    cls = load_class(spec)
    try:
        policy = cls()
    except TypeError as err:
        raise ValueError(f"{spec!r} must be made with no arguments ({err})") from None
    if not callable(getattr(policy, "predict", None)):
        raise ValueError(f"{spec!r} has no predict(observation, state, episode_start, deterministic)")
    return f"added:{spec.rsplit(':', 1)[1]}", policy


def check_lists(plans: dict[str, dict[int, tuple]], lists_csv: Path) -> None:
    """Raise ValueError unless the rebuilt ``plans`` are the lists of ``lists_csv`` (events
    identical; references within the cross-machine tolerance)."""
    rows = read_csv(lists_csv)
    seen = 0
    for r in rows:
        plan = plans.get(r["scenario"], {}).get(int(r["list_seed"]))
        if plan is None:
            raise ValueError(f"the rebuilt lists lack {r['scenario']} list {r['list_seed']}")
        e = plan[int(r["event"])]
        if e.topology != r["topology"] or e.disturbance.name != r["disturbance"]:
            raise ValueError(f"{r['scenario']} list {r['list_seed']} event {r['event']} is {e.disturbance.name!r} in "
                             f"{e.topology}, not {r['disturbance']!r} in {r['topology']} as lists.csv says")
        for k, v in e.refs.items():
            if not np.isclose(v, float(r[f"ref_{k}"]), rtol=CROSS_MACHINE_RTOL, atol=0):
                raise ValueError(f"{r['scenario']} list {r['list_seed']} event {r['event']}: reference {k} {v!r} "
                                 f"differs from lists.csv's {r[f'ref_{k}']}")
        seen += 1
    if seen != sum(len(p) for plans_ in plans.values() for p in plans_.values()):
        raise ValueError("the rebuilt lists hold events lists.csv does not")


def run_added(specs: list[str], source: Path, out: Path, jobs: int = 1) -> Path:
    """Evaluate each tuner of ``specs`` on the lists of the benchmark in ``source``; write the
    combined rows, summary and ``benchmark.md`` in ``out``. Returns ``out / "benchmark.md"``.

    Raises:
        ValueError: A bad spec, or lists that differ from the source's.
        gfm_env.provenance.ProvenanceError: A source file missing or damaged (named).
    """
    import pandas as pd

    from gfm_env.executor import LocalExecutor
    from gfm_env.experiments.benchmark_report import BASELINE, episodes_from, write_markdown, write_report
    from gfm_env.experiments.protocol import Entry, budget_of, evaluate_roster, evaluation_lists

    source, out = Path(source), Path(out)
    if source.resolve() == out.resolve():
        raise ValueError("--out must differ from --from: the tracked results are not rewritten")
    for name in SOURCE_FILES:
        verified(source / name)
    added = [parse_spec(s) for s in specs]
    names = [n for n, _ in added]
    if len(set(names)) != len(names):
        raise ValueError(f"two tuners would share a row name: {names}")
    budget = budget_of(source)
    plans = evaluation_lists(budget)
    check_lists(plans, source / "lists.csv")
    with LocalExecutor(jobs) as executor:
        traces = evaluate_roster([Entry(n, p) for n, p in added], plans, budget.n_events, executor)
    static = read_frame(source / "static_oracle.csv")
    episodes = records(read_frame(source / "episodes.csv"))
    totals = {(r["scenario"], r["list_seed"]): (r["J_total"], r["J_avoidable"]) for r in episodes
              if r["agent"] == BASELINE}
    new = [r for r in episodes_from(pd.DataFrame(traces), read_frame(source / "oracle.csv"),
                                    dict(zip(zip(static["scenario"], static["list_seed"]), static["J_total"])),
                                    baseline_totals=totals)
           if not r["agent"].endswith("_oracle")]
    out.mkdir(parents=True, exist_ok=True)
    for name in SOURCE_FILES:
        if name != "episodes.csv":
            shutil.copy2(source / name, out / name)
            shutil.copy2(source / (name + ".stamp.json"), out / (name + ".stamp.json"))
    write_csv(out / "episodes.csv", [*episodes, *new])
    stamp = make_stamp("benchmark-v3:added", code=(run_added,), source=str(source.resolve()), added=specs)
    seal(out / "episodes.csv", stamp)
    write_report(out)
    for name in ("summary.csv", "learning_curve.csv", "learning_curve.png", "benchmark_droop_cost.png"):
        seal(out / name, stamp)
    md = write_markdown(out)
    text = md.read_text()
    text += (f"- Added on these frozen lists, nothing else re-run: {', '.join(f'`{s}`' for s in specs)} (rows "
             f"{', '.join(re.sub('^added:', '', n) for n in names)}).\n")
    md.write_text(text)
    seal(md, stamp)
    logger.info("added %s: %d episode rows -> %s", names, len(new), out)
    return md
