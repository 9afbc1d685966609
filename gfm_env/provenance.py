"""Provenance stamps for result files and checkpoints, and the checks that make resuming safe.

Every file a job writes gets a sidecar ``<name>.stamp.json`` holding

- the *stamp*: what made the file, i.e. the job (``kind``), a hash of its configuration,
  a hash of the event lists it ran on, its budgets, and the package version; plus, for
  the record only, the git commit and the time;
- the file's SHA-256 and size, so a truncated or edited file is caught.

A job skips a step only when :func:`status` is ``"ok"``: the sidecar exists, its stamp's
key fields equal the ones the job would write now, and the file's hash matches. A
``"stale"`` file (made by another configuration, budget, event list or version) is
redone; a ``"corrupt"`` one (truncated, hash mismatch, unreadable sidecar) is redone
with a warning naming it. Readers that must not guess use :func:`verified`, which
raises :class:`ProvenanceError` naming the file.

The stamp's key also holds a hash of the *code* that shapes the file's numbers
(:func:`code_hash`: the compiled core, the model and events, scoring, the env and, for
agent results, the agents and training), computed from each source's syntax tree with
its docstrings dropped, so a fix that changes no configuration still stales what it
touches, while a docstring, a comment, the README or an unrelated module does not. The
commit is recorded, not compared: it changes with every edit anywhere.
"""

from __future__ import annotations

import ast
import dataclasses
import datetime
import functools
import hashlib
import json
import logging
import os
import subprocess
from pathlib import Path
from typing import Any, Literal

logger = logging.getLogger(__name__)

SUFFIX = ".stamp.json"
#: The cross-machine side of the reproducibility contract (README, docs/reproducibility.md):
#: a reward, a J or an oracle J* computed on another x86-64 CPU agrees with this machine's
#: to this relative tolerance (measured: at most 1.3e-10, scripts/cross_target.py).
#: Within one machine and one cache state, the same seed gives the same bits.
CROSS_MACHINE_RTOL = 1e-7
#: Stamp fields recorded for information only (not compared).
RECORD_ONLY = ("commit", "created")
Status = Literal["ok", "missing", "stale", "corrupt"]


class ProvenanceError(RuntimeError):
    """A result file is missing, truncated, or was made by another configuration."""


def _canonical(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {"__class__": type(obj).__name__,
                **{f.name: _canonical(getattr(obj, f.name)) for f in dataclasses.fields(obj)}}
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if hasattr(obj, "tolist"):  # numpy scalars and arrays
        return _canonical(obj.tolist())
    if isinstance(obj, float):
        return repr(obj)  # exact: repr round-trips
    return obj


def content_hash(*objs: Any, length: int = 16) -> str:
    """A stable hash of dataclasses, dicts, sequences and scalars (floats exactly)."""
    text = json.dumps([_canonical(o) for o in objs], sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:length]


@functools.cache
def commit() -> str:
    """The git commit of the source tree this package runs from (``-dirty`` if it has
    uncommitted changes), or ``"unknown"`` outside a checkout (an installed wheel)."""
    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        return "unknown"
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("-dirty" if dirty else "")


#: The sources whose code shapes a number, by group (globs relative to the folder that
#: holds the ``gfm_env`` and ``agents`` packages). What a stamp covers is a tuple of groups.
CODE_GROUPS: dict[str, tuple[str, ...]] = {
    # the model, the network, the compiled core and the events
    "physics": ("gfm_env/case68.py", "gfm_env/network.py", "gfm_env/parameters.py", "gfm_env/devices.py",
                "gfm_env/modes.py", "gfm_env/interface.py", "gfm_env/model.py", "gfm_env/solver.py",
                "gfm_env/integrate.py",
                "gfm_env/system.py", "gfm_env/simulator.py", "gfm_env/scenarios.py", "gfm_env/areas.py",
                "gfm_env/paper.py", "gfm_env/data/*.csv"),
    "scoring": ("gfm_env/metrics.py", "gfm_env/evaluate.py"),
    # what an env charges and shows, and the registered ids
    "env": ("gfm_env/config.py", "gfm_env/env.py", "gfm_env/observation.py", "gfm_env/__init__.py"),
    # the tuners and the SB3 glue, training and its hyperparameters
    "agents": ("agents/*.py", "agents/hyperparams/*.yml", "gfm_env/experiments/training.py"),
    # how the benchmark searches, rolls out and counts
    "benchmark": ("gfm_env/experiments/benchmark.py", "gfm_env/experiments/tuners.py",
                  "gfm_env/experiments/hpsearch.py", "gfm_env/experiments/tune.py", "gfm_env/experiments/rollouts.py",
                  "gfm_env/experiments/oracle.py", "gfm_env/experiments/mimo_oracle.py",
                  "gfm_env/experiments/protocol.py"),
    # the statistics, tables and figures drawn from result files
    "report": ("gfm_env/experiments/benchmark_report.py", "gfm_env/experiments/statistics.py", "gfm_env/figures.py",
               "gfm_env/results.py"),
    # the weights study's arithmetic on the simulated terms
    "weights": ("gfm_env/experiments/weights.py",),
    # the paper's sweeps and figures: the gain sweep, the Fig. 5 event, the calibration's variants
    "sweeps": ("gfm_env/experiments/sweep.py", "gfm_env/experiments/fig5.py", "gfm_env/experiments/calibrate.py"),
}
#: What a simulated result depends on (a sweep, an oracle, a calibration).
SIMULATION = ("physics", "scoring", "env")
#: What an agent's result depends on besides (training runs, rollouts, benchmark rows).
AGENT_RESULTS = (*SIMULATION, "agents")
#: A sweep's, a calibration's or a paper figure's results.
SWEEPS = (*SIMULATION, "sweeps")
#: A benchmark step's results (search, training, evaluation, episode rows).
BENCHMARK = (*AGENT_RESULTS, "benchmark")
#: A report drawn from result files (its numbers depend on the statistics, not on the simulation).
REPORT = ("report",)


def _source_text(path: Path) -> bytes:
    """A source's content as it shapes numbers: a Python file's syntax tree without its
    docstrings (and so without comments or layout), any other file's bytes."""
    if path.suffix != ".py":
        return path.read_bytes()
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list):
            kept = [stmt for stmt in body if not (isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant)
                                                  and isinstance(stmt.value.value, str))]
            node.body = kept or [ast.Pass()]
    return ast.dump(tree, annotate_fields=False, include_attributes=False).encode()


def source_root() -> Path:
    """The folder holding the ``gfm_env`` and ``agents`` packages (a checkout, or site-packages)."""
    return Path(__file__).resolve().parents[1]


@functools.cache
def code_hash(groups: tuple[str, ...] = SIMULATION, root: Path | None = None) -> str:
    """Hash of the code of ``groups`` (:data:`CODE_GROUPS`), docstrings and comments aside.

    Raises:
        ValueError: An unknown group, or a group whose files are missing under ``root``.
    """
    root = source_root() if root is None else Path(root)
    h = hashlib.sha256()
    for group in groups:
        if group not in CODE_GROUPS:
            raise ValueError(f"code group must be one of {sorted(CODE_GROUPS)}, got {group!r}")
        for pattern in CODE_GROUPS[group]:
            files = sorted(root.glob(pattern))
            if not files:
                raise ValueError(f"code group {group!r}: no file matches {pattern!r} under {root}")
            for f in files:
                h.update(f.relative_to(root).as_posix().encode() + b"\0" + _source_text(f) + b"\0")
    return h.hexdigest()[:16]


def make_stamp(kind: str, code: tuple[str, ...] = SIMULATION, **fields: Any) -> dict[str, Any]:
    """A stamp: the job, its key fields (config hash, event hash, budgets, ...), the version,
    and the hash of the code groups ``code`` (:func:`code_hash`) that shape the file."""
    from gfm_env import __version__

    return {"kind": kind, "gfm_env_version": __version__, "code": {"groups": list(code), "hash": code_hash(code)},
            **_canonical(fields), "commit": commit(),
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")}


def _key(stamp: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in stamp.items() if k not in RECORD_ONLY}


def sidecar(path: Path) -> Path:
    return path.with_name(path.name + SUFFIX)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def seal(path: Path, stamp: dict[str, Any], extra: dict[str, Any] | None = None) -> None:
    """Write the sidecar of ``path`` (already written) with ``stamp`` and the file's hash."""
    path = Path(path)
    record = {"stamp": stamp, "sha256": _sha256(path), "bytes": path.stat().st_size, **(extra or {})}
    tmp = sidecar(path).with_suffix(".tmp")
    tmp.write_text(json.dumps(record, indent=1))
    os.replace(tmp, sidecar(path))


def write_text(path: Path, text: str, stamp: dict[str, Any]) -> None:
    """Write ``text`` to ``path`` atomically, then seal it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    seal(path, stamp)


def read_sidecar(path: Path) -> dict[str, Any] | None:
    """The sidecar record of ``path``, or None if it is missing or unreadable."""
    try:
        record = json.loads(sidecar(Path(path)).read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) and "stamp" in record and "sha256" in record else None


def status(path: Path, stamp: dict[str, Any] | None = None) -> Status:
    """Whether ``path`` is intact and (if ``stamp`` is given) made by the same job."""
    path = Path(path)
    if not path.exists():
        return "missing"
    record = read_sidecar(path)
    if record is None or record.get("sha256") != _sha256(path):
        return "corrupt"
    if stamp is not None and _key(record["stamp"]) != _key(stamp):
        return "stale"
    return "ok"


def up_to_date(path: Path, stamp: dict[str, Any], what: str = "") -> bool:
    """True when ``path`` can be reused; otherwise say why it will be redone and return False."""
    state = status(path, stamp)
    if state == "ok":
        return True
    if state == "corrupt":
        logger.warning("%s is truncated or does not match its stamp; redoing %s", path, what or "it")
    elif state == "stale":
        differs = sorted(k for k, v in _key(stamp).items() if _key(read_sidecar(path)["stamp"]).get(k) != v)
        logger.info("%s was made by another run (differs in %s); redoing %s", path, ", ".join(differs), what or "it")
    return False


def verified(path: Path, stamp: dict[str, Any] | None = None) -> Path:
    """``path`` if it is intact (and made by ``stamp``'s job); else :class:`ProvenanceError` naming it."""
    state = status(path, stamp)
    if state == "missing":
        raise ProvenanceError(f"{path} does not exist")
    if state == "corrupt":
        raise ProvenanceError(f"{path} is truncated or corrupted (its hash does not match {sidecar(Path(path)).name}, "
                              f"or that file is missing); rerun the job that makes it")
    if state == "stale":
        raise ProvenanceError(f"{path} was made by another configuration, budget or version than asked for; "
                              f"rerun the job (or pass --force)")
    return Path(path)
