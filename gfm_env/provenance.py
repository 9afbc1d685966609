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

The commit is recorded but not compared: a commit that changes an env's dynamics or
reward comes with a new env id version or package version, which is compared.
"""

from __future__ import annotations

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


def make_stamp(kind: str, **fields: Any) -> dict[str, Any]:
    """A stamp: the job, its key fields (config hash, event hash, budgets, ...), the version."""
    from gfm_env import __version__

    return {"kind": kind, "gfm_env_version": __version__, **_canonical(fields), "commit": commit(),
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
