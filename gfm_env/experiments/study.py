"""The study runner: a job as a list of stamped, resumable steps in one results folder.

A :class:`Study` declares its :class:`Step` s; each names the files it writes, the files
of earlier steps it reads, the fields that define it (budgets, configuration and event
hashes, computed when the step comes up) and its entry points besides its own function. The
runner owns what every job needs and no step repeats:

- **Freshness and resume.** A step is skipped when every output is intact and sealed
  with the stamp the step would write now (:func:`gfm_env.provenance.up_to_date`): its
  fields, the hash of every file it reads and the hash of its code. Otherwise it runs and
  the runner seals its outputs. An interrupted study therefore resumes at the first step
  whose outputs are missing, damaged or made by other inputs, and a change upstream
  (another budget, another oracle, edited code) redoes everything downstream of it.
- **One writer.** The folder is locked for the run (:func:`gfm_env.results.folder_lock`).
- **The executor's lifetime.** A study that made its own executor closes it at the end,
  at once if a step raised.
- **The run record** (``run.json``, or the study's ``record_name``): every invocation,
  finished or interrupted (start, end, wall time, the seconds of each step or ``"reused"``,
  the step it was interrupted in, executor, host, commit), and the wall time and each
  step's time summed over them, so a study finished across interruptions (an exception,
  Ctrl-C, SIGTERM) reports what it really took. A
  record that is damaged is set aside (named) and a new one begun.

Steps write their files with :meth:`Study.write_csv` (atomic) or any writer of their own;
the runner seals them afterwards.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import logging
import os
import platform
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gfm_env.codehash import Entry
from gfm_env.executor import Executor, LocalExecutor
from gfm_env.provenance import (
    ProvenanceError,
    commit,
    make_stamp,
    read_sidecar,
    seal,
    status,
    up_to_date,
    verified,
    why_stale,
)
from gfm_env.results import folder_lock, write_csv

logger = logging.getLogger(__name__)

RUN_RECORD = "run.json"


def check_counts(obj: Any, *names: str) -> None:
    """Raise naming the first of the attributes ``names`` of ``obj`` (a study's budget) that is
    not a positive integer (a bool is not one).

    Raises:
        ValueError: ``"<name> must be a positive integer, got <value>"``.
    """
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not (isinstance(value, int) and value > 0):
            raise ValueError(f"{name} must be a positive integer, got {value!r}")


def sealed_as(path: Path, sha256: str | None) -> bool:
    """Whether ``path`` is intact under its seal and is the file whose hash is ``sha256``
    (what a step's output recorded of a file it made but does not seal itself)."""
    return status(path) == "ok" and (read_sidecar(path) or {}).get("sha256") == sha256


@dataclass(frozen=True)
class Step:
    """One step of a study.

    Attributes:
        name: The step's name (in logs, the stamp's kind and the run record).
        outputs: Files the step writes, relative to the study's folder.
        run: Does the work; called with no arguments.
        fields: Returns what defines the step besides its inputs' hashes and its code
            (budgets, configuration and event-list hashes); called only when the step
            comes up, so it may read earlier steps' files.
        reads: Files of earlier steps the step reads; their hashes enter its stamp.
        code: Entry points besides ``run`` whose code shapes the step's numbers; ``run`` is
            one always (its code and everything it reaches: :mod:`gfm_env.codehash`).
        intact: Whether what the step makes besides its outputs (a training run's models,
            sealed by the runs themselves) is still there as its outputs record it; when
            not, the step is redone even though its outputs are fresh.
    """

    name: str
    outputs: tuple[str, ...]
    run: Callable[[], None]
    fields: Callable[[], Mapping[str, Any]] = dict
    reads: tuple[str, ...] = ()
    code: tuple[Entry, ...] = ()
    intact: Callable[[], bool] = lambda: True


@dataclass
class Study:
    """A job in the folder ``out``: subclasses define :meth:`steps` (and usually ``kind``).

    Args:
        out: The results folder.
        force: Redo every step, whatever is on disk.
        executor: Runs the steps' tasks; default a :class:`~gfm_env.executor.LocalExecutor`
            of ``jobs`` processes, made when first needed and closed by :meth:`run`.
        jobs: Processes of that default executor.
    """

    out: Path
    force: bool = False
    executor: Executor | None = None
    jobs: int = 1
    kind: str = field(default="study", init=False)
    #: The run record's file name (a folder can hold the records of several studies).
    record_name: str = field(default=RUN_RECORD, init=False)
    _owned: bool = field(default=False, init=False, repr=False)

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        check_counts(self, "jobs")
        if self.executor is None:
            self.executor = LocalExecutor(self.jobs)
            self._owned = True

    # -- what a study defines ------------------------------------------------------------------
    def steps(self) -> Sequence[Step]:
        raise NotImplementedError

    def record_fields(self) -> dict[str, Any]:
        """What the run record says about this study besides its invocations (its budget)."""
        return {}

    # -- helpers for steps ---------------------------------------------------------------------
    def path(self, name: str) -> Path:
        return self.out / name

    def write_csv(self, name: str, rows: Sequence[dict[str, Any]]) -> Path:
        """Write ``rows`` to the study's file ``name`` atomically (the runner seals it)."""
        path = self.path(name)
        write_csv(path, rows)
        return path

    def stamp(self, step: Step) -> dict[str, Any]:
        """The stamp ``step`` seals its outputs with: its fields, its inputs' hashes, its code."""
        inputs = {}
        for name in step.reads:
            record = read_sidecar(verified(self.path(name)))
            inputs[name] = record["sha256"]
        return make_stamp(f"{self.kind}:{step.name}", code=(step.run, *step.code), **dict(step.fields()),
                          inputs=inputs)

    def fresh(self, step: Step, stamp: dict[str, Any]) -> bool:
        if self.force or not all(up_to_date(self.path(o), stamp, f"{self.kind} {step.name}") for o in step.outputs):
            return False
        if not step.intact():
            logger.warning("%s %s: its outputs are fresh, but what they record is missing or changed; redoing it",
                           self.kind, step.name)
            return False
        return True

    def plan(self) -> list[tuple[str, str]]:
        """What :meth:`run` would do now, without doing it: per step, ``"reuse"`` or why it
        would be redone (an output missing, damaged or made by other fields or code, the
        files whose code changed named; or an input that an earlier step remakes)."""
        out: list[tuple[str, str]] = []
        redone: set[str] = set()
        for step in self.steps():
            upstream = sorted(set(step.reads) & redone)
            if upstream:
                reason = f"redo: reads {', '.join(upstream)}, which an earlier step remakes"
            elif self.force:
                reason = "redo: --force"
            else:
                reason = self._why_redo(step)
            if reason != "reuse":
                redone.update(step.outputs)
            out.append((step.name, reason))
        return out

    def _why_redo(self, step: Step) -> str:
        try:
            stamp = self.stamp(step)
        except ProvenanceError as err:
            return f"redo: an input is not usable ({err})"
        for name in step.outputs:
            state = status(self.path(name), stamp)
            if state == "missing":
                return f"redo: {name} is missing"
            if state == "corrupt":
                return f"redo: {name} does not match its seal (truncated or edited)"
            if state == "stale":
                return f"redo: {name} {why_stale(self.path(name), stamp)}"
        if not step.intact():
            return "redo: its outputs are fresh, but what they record (models, checkpoints) is missing or changed"
        return "reuse"

    # -- the runner ------------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Every step in order (see the module docstring); returns this invocation's record.

        The record is written however the invocation ends: finished, or interrupted by an
        exception, Ctrl-C or SIGTERM (which raises ``SystemExit`` here, so the executor is
        closed and the time spent, the interrupted step's included, is counted)."""
        self.out.mkdir(parents=True, exist_ok=True)
        started = time.time()
        seconds: dict[str, float | str] = {}
        state = {"ok": False, "at": None}
        with folder_lock(self.out), _sigterm_raises():
            try:
                for step in self.steps():
                    stamp = self.stamp(step)
                    if self.fresh(step, stamp):
                        seconds[step.name] = "reused"
                        logger.info("%s %s: up to date", self.kind, step.name)
                        continue
                    t0 = time.perf_counter()
                    state["at"] = step.name
                    try:
                        step.run()
                    finally:
                        seconds[step.name] = time.perf_counter() - t0
                    for name in step.outputs:
                        if not self.path(name).exists():
                            raise RuntimeError(f"{self.kind} step {step.name!r} did not write {name}")
                        seal(self.path(name), stamp)
                    state["at"] = None
                    logger.info("%s %s: %.1f s", self.kind, step.name, seconds[step.name])
                state["ok"] = True
            finally:
                if self._owned and self.executor is not None:
                    self.executor.close(wait=state["ok"])
                record = self._record(started, seconds, state["at"])
                if self._owned:
                    self.executor = LocalExecutor(self.jobs)  # a later run() gets a fresh one
            return record

    def _record(self, started: float, seconds: dict[str, float | str], interrupted: str | None) -> dict[str, Any]:
        path = self.path(self.record_name)
        previous: list[dict[str, Any]] = []
        if path.exists():
            if status(path) == "ok":
                try:
                    previous = list(json.loads(path.read_text())["invocations"])
                except (ValueError, KeyError, TypeError):
                    previous = []
            else:
                aside = path.with_name(path.name + ".damaged")
                os.replace(path, aside)
                logger.warning("%s does not match its seal (edited or damaged); set aside as %s, a new record "
                               "begun", path, aside.name)
        finished = time.time()
        invocation = {
            "started": datetime.datetime.fromtimestamp(started, datetime.UTC).isoformat(timespec="seconds"),
            "finished": datetime.datetime.fromtimestamp(finished, datetime.UTC).isoformat(timespec="seconds"),
            "wall_time_s": round(finished - started, 1), "steps_s": seconds,
            "executor": self.executor.name if self.executor is not None else "none",
            "workers": self.executor.workers if self.executor is not None else 0,
            "host": platform.node(), "cpus": os.cpu_count(), "commit": commit(),
            **({"interrupted": interrupted} if interrupted else {})}
        invocations = [*previous, invocation]
        step_totals: dict[str, float] = {}
        for inv in invocations:
            for name, s in inv["steps_s"].items():
                if isinstance(s, (int, float)):
                    step_totals[name] = step_totals.get(name, 0.0) + s
        record = {"kind": self.kind, **self.record_fields(),
                  "wall_time_s": round(sum(inv["wall_time_s"] for inv in invocations), 1),
                  "step_time_s": {k: round(v, 1) for k, v in step_totals.items()},
                  "invocations": invocations}
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(record, indent=1))
        os.replace(tmp, path)
        seal(path, make_stamp(f"{self.kind}:run", code=()))
        return record


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """SIGTERM raises ``SystemExit(143)`` for the block (in the main thread), so a study's
    ``finally`` runs: its workers are stopped and its run record counts the invocation."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def read_run_record(path: Path) -> dict[str, Any]:
    """A study's ``run.json``, verified against its seal.

    Raises:
        gfm_env.provenance.ProvenanceError: The record is missing or damaged (named).
    """
    return json.loads(verified(Path(path)).read_text())
