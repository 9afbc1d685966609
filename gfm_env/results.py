"""Result files: CSV rows written atomically (an interrupted run never leaves half a file) and
read back as typed DataFrames (:func:`read_frame`), the generated blocks of a README, and one
writer per results folder (:func:`folder_lock`)."""

from __future__ import annotations

import contextlib
import csv
import fcntl
import json
import logging
import os
import socket
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import pandas as pd

logger = logging.getLogger(__name__)

#: The lock file a job holds in its results folder.
LOCK_NAME = ".gfm_env.lock"
_held: dict[Path, int] = {}  # folder -> depth of this process's holds (the lock is re-entrant)


class FolderBusy(RuntimeError):
    """A results folder is in use by another running job."""


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """Be the one writer of ``folder`` for the block: a second job on it refuses at once.

    The lock is an advisory ``flock`` on ``folder/.gfm_env.lock``, which holds the pid,
    host and command of the job that has it. The kernel releases it when that process
    ends, however it ends, so a lock left by a dead job is taken over (and said so). The
    lock is re-entrant within a process (a reproduction holds its folder while its
    benchmark step takes its own).

    Raises:
        FolderBusy: Another live process holds the lock; the message names it.
    """
    folder = Path(folder).resolve()
    if folder in _held:
        _held[folder] += 1
        try:
            yield
        finally:
            _held[folder] -= 1
        return
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = _read_holder(fd)
        os.close(fd)
        raise FolderBusy(f"{folder} is in use by another gfm-env job ({holder}); wait for it to finish or "
                         "give another --out") from None
    previous = _read_holder(fd)
    if previous != "nobody":
        logger.info("%s: taking over the lock left by a job that is no longer running (%s)", folder, previous)
    os.ftruncate(fd, 0)
    os.pwrite(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                              "command": " ".join(sys.argv)}).encode(), 0)
    _held[folder] = 1
    try:
        yield
    finally:
        del _held[folder]
        os.ftruncate(fd, 0)
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def _read_holder(fd: int) -> str:
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode() or "null")
    except (OSError, ValueError):
        return "unknown"
    if not isinstance(info, dict):
        return "nobody"
    return f"pid {info.get('pid')} on {info.get('host')}: {info.get('command')}"


def write_csv(path: Path, rows: Sequence[dict], fieldnames: Sequence[str] | None = None) -> None:
    """Write ``rows`` to ``path`` through a temporary file and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fieldnames is None:
        fieldnames = list(dict.fromkeys(k for row in rows for k in row))
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(fieldnames))
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)


def read_csv(path: Path) -> list[dict[str, str]]:
    """All rows of a CSV file as dicts of strings."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def read_frame(path: Path) -> pd.DataFrame:
    """A CSV file of :func:`write_csv` as a DataFrame of typed columns: integers, floats read
    back exactly (the files hold their ``repr``), "True"/"False" columns as booleans, empty
    cells and "nan" as NaN, the rest as strings (a "NA" or "None" stays a string)."""
    import pandas as pd

    # pandas 3 parses floats exactly by default (and deprecates the option); pandas 2 needs it.
    exact = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}
    return pd.read_csv(path, keep_default_na=False, na_values=["", "nan"], **exact)


def records(frame: pd.DataFrame) -> list[dict]:
    """The rows of ``frame`` as dicts of Python values (for :func:`write_csv`: a numpy float's
    text is not its ``repr``)."""
    return frame.to_dict("records")


def replace_block(path: Path, begin: str, end: str, body: str) -> None:
    """Rewrite the text between the marker lines ``begin`` and ``end`` of ``path`` (a README's
    generated block) with ``body``.

    Raises:
        ValueError: ``path`` lacks either marker.
    """
    path = Path(path)
    text = path.read_text()
    if begin not in text or end not in text:
        raise ValueError(f"{path} has no generated block; add the lines\n{begin}\n{end}")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    path.write_text(head + begin + "\n" + body + end + tail)
