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

The stamp's key also holds a hash of the *code* behind the file (:func:`code_record`): the
step's entry points and everything of the project they reach, found from the code itself
(:mod:`gfm_env.codehash`: their imports and names, followed inside the project, and the
data files those read), each source hashed as its syntax tree without docstrings. So an
edit that moves a number stales every result whose code reaches it, while a docstring, a
comment, the README or a module outside the closure does not; a stale file's message
names the files whose code changed. The commit is recorded, not compared: it changes with
every edit anywhere.
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import hashlib
import inspect
import json
import logging
import os
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from gfm_env.codehash import PACKAGES, Entry, changed_files, closure, entry_name

logger = logging.getLogger(__name__)

SUFFIX = ".stamp.json"
#: The cross-machine side of the reproducibility contract (README, docs/reproducibility.md):
#: a reward, a J or an oracle J* computed on another x86-64 CPU agrees with this machine's
#: to this relative tolerance (measured: at most 1.3e-10, scripts/cross_target.py).
#: Within one machine and one cache state, the same seed gives the same bits.
CROSS_MACHINE_RTOL = 1e-7
#: Stamp fields recorded for information only (not compared): the per-file code hashes name
#: what changed when the code hash differs.
RECORD_ONLY = ("commit", "created", "code_parts")
Status = Literal["ok", "missing", "stale", "corrupt"]


class ProvenanceError(RuntimeError):
    """A result file is missing, truncated, or was made by another configuration."""


def _canonical(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        # A class may say how its fields are hashed (EnvConfig: a deprecated spelling as the one it stood for).
        fields = (obj._canonical_fields() if hasattr(obj, "_canonical_fields")
                  else {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)})
        return {"__class__": type(obj).__name__, **{k: _canonical(v) for k, v in fields.items()}}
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


def source_root() -> Path:
    """The folder holding the ``gfm_env`` and ``agents`` packages (a checkout, or site-packages)."""
    return Path(__file__).resolve().parents[1]


def code_record(entries: Sequence[Entry], root: Path | None = None) -> tuple[dict[str, Any], dict[str, str]]:
    """What a stamp says of the code behind a result: ``({"entries", "hash"}, parts)``.

    ``entries`` are the functions that compute the result (:mod:`gfm_env.codehash`); the
    hash covers everything of the project they reach, found from the code itself, and the
    data files it reads. An entry outside the project's packages (a user's own study) is
    hashed as its source. ``parts`` (per file, the hash of what of it is reached) is kept
    for the record, to name what changed when a result goes stale.

    Raises:
        ValueError: An entry named by a string that is not in the project's sources.
    """
    root = source_root() if root is None else Path(root)
    own, foreign = [], []
    for entry in entries:
        name = entry_name(entry)
        (own if name.split(":")[0].split(".")[0] in PACKAGES else foreign).append((name, entry))
    parts: dict[str, str] = {}
    if own:
        parts.update(closure([e for _, e in own], root).parts)
    for name, entry in foreign:
        if isinstance(entry, str):
            raise ValueError(f"entry point {name!r} is not in the project's packages {PACKAGES}; pass the function")
        try:
            source = inspect.getsource(getattr(entry, "__func__", entry))
        except (OSError, TypeError):
            source = name
        parts[f"<{name}>"] = hashlib.sha256(source.encode()).hexdigest()[:16]
    digest = hashlib.sha256("".join(f"{k}\0{v}\0" for k, v in sorted(parts.items())).encode()).hexdigest()[:16]
    return {"entries": sorted(name for name, _ in own + foreign), "hash": digest}, parts


def code_hash(entries: Sequence[Entry], root: Path | None = None) -> str:
    """The hash of the code ``entries`` reach (:func:`code_record`), docstrings and comments aside."""
    return code_record(entries, root)[0]["hash"]


def make_stamp(kind: str, code: Sequence[Entry] = (), **fields: Any) -> dict[str, Any]:
    """A stamp: the job, its key fields (config hash, event hash, budgets, ...), the version,
    and the hash of the code the entry points ``code`` reach (:func:`code_record`)."""
    from gfm_env import __version__

    record, parts = code_record(code)
    return {"kind": kind, "gfm_env_version": __version__, "code": record, **_canonical(fields),
            "code_parts": parts, "commit": commit(),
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
        logger.info("%s was made by another run (%s); redoing %s", path, why_stale(path, stamp), what or "it")
    return False


def why_stale(path: Path, stamp: dict[str, Any]) -> str:
    """What differs between the stamp ``path`` was sealed with and ``stamp``: the key fields,
    and for the code the files whose reached code changed."""
    old = (read_sidecar(path) or {}).get("stamp", {})
    differs = sorted(k for k, v in _key(stamp).items() if _key(old).get(k) != v)
    differs += sorted(k for k in _key(old) if k not in _key(stamp))
    notes = []
    for k in differs:
        if k == "code":
            files = changed_files(old.get("code_parts") or {}, stamp.get("code_parts") or {})
            if "code_parts" not in old:
                notes.append("code: made before the code was hashed by its closure")
            elif files:
                notes.append("code changed in " + ", ".join(files[:6]) + (" ..." if len(files) > 6 else ""))
            else:
                notes.append("code: other entry points")
        else:
            notes.append(k)
    return "differs in " + "; ".join(notes) if notes else "differs"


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
