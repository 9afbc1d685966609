"""Command-line checks every job shares: counts, output paths and the results folder's lock.

Each check exits through ``parser.error`` (status 2, the flag named, no traceback), so a
bad flag never reaches the job.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import tempfile
from collections.abc import Iterator
from pathlib import Path

from gfm_env.results import FolderBusy, folder_lock


def require_positive(parser: argparse.ArgumentParser, args: argparse.Namespace, *flags: str) -> None:
    """Exit naming the first of ``flags`` (attribute names) that was given and is not a
    positive number; flags left at None are skipped."""
    for flag in flags:
        value = getattr(args, flag)
        if value is not None and not (math.isfinite(value) and value > 0):
            kind = "integer" if isinstance(value, int) else "number"
            parser.error(f"--{flag.replace('_', '-')} must be a positive {kind}, got {value}")


def check_out(parser: argparse.ArgumentParser, path: Path, folder: bool = True, flag: str = "--out") -> None:
    """Exit naming ``flag`` unless ``path`` can be written as a folder (``folder``) or a file:
    not an existing file where a folder is wanted (or the reverse), nor under a file, and its
    nearest existing folder takes a file (not read-only, not another user's)."""
    path = Path(path)
    if folder and path.exists() and not path.is_dir():
        parser.error(f"{flag} must be a folder, got the file {path}")
    if not folder and path.is_dir():
        parser.error(f"{flag} must be a file, got the folder {path}")
    for parent in (path, *path.parents) if folder else path.parents:  # a file is replaced: its folder takes it
        if parent.exists():
            if not parent.is_dir():
                parser.error(f"{flag}: {parent} is a file, so {path} cannot be made")
            try:  # can the job write there (a read-only mount, a folder of another user's, /proc)?
                with tempfile.TemporaryFile(dir=parent):
                    pass
            except OSError as err:
                parser.error(f"{flag}: {path} cannot be written ({parent}: {err.strerror or err})")
            break


@contextlib.contextmanager
def locked(parser: argparse.ArgumentParser, folder: Path, flag: str = "--out") -> Iterator[None]:
    """Hold the results folder's lock (:func:`gfm_env.results.folder_lock`) for the block;
    exit naming ``flag`` when another running job holds it."""
    try:
        lock = folder_lock(folder)
        lock.__enter__()
    except FolderBusy as err:
        parser.error(f"{flag}: {err}")
    except OSError as err:
        parser.error(f"{flag}: {folder} cannot be written ({err.strerror or err}: {err.filename or folder})")
    try:
        yield
    finally:
        lock.__exit__(None, None, None)
