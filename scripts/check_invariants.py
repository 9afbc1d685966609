"""Do the quick jobs still write the same result files, byte for byte? (A refactor's invariant.)

Runs ``gfm-env sweep --quick``, ``benchmark --quick``, ``spatial --quick`` and ``reproduce
--quick`` in fresh folders under ``--work`` and hashes every result file they write:
the CSV, JSON, Markdown and PNG files, stamps aside (``*.stamp.json``), the run records
aside (they hold times), caches and models aside (``oracle_cache/``, ``rl/``, ``search/``:
their names and bytes carry hashes of the code, not results), and in Markdown the
wall-time line (a time, not a result) and the folder's own path, and in CSV files the columns of model-file hashes
(:data:`HASH_COLUMNS`: a zip's bytes hold the time it was written). ``--save`` writes the
manifest; ``--against`` compares with a saved one and exits 1 on any difference, listing
it; ``--dirs BEFORE AFTER`` compares two work folders already made. Usage::

    python scripts/check_invariants.py --save results/invariants_before.json
    python scripts/check_invariants.py --against results/invariants_before.json
    python scripts/check_invariants.py --dirs /tmp/before /tmp/after
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
JOBS = {"sweep": ["sweep", "--quick"], "benchmark": ["benchmark", "--quick"], "spatial": ["spatial", "--quick"],
        "reproduce": ["reproduce", "--quick"]}
SKIP_DIRS = {"oracle_cache", "rl", "search", "trials"}


#: CSV columns that hold hashes of model files: a zip records when it was written, so its
#: bytes differ between two runs that trained the same model (the rollouts show they did).
HASH_COLUMNS = ("final_sha256", "checkpoints")


def digest(path: Path, folder: Path) -> str:
    data = path.read_bytes()
    if path.suffix == ".md":
        data = b"\n".join(line for line in data.split(b"\n") if not line.startswith(b"- Wall time"))
        data = data.replace(str(folder).encode(), b"<out>")  # a report names the folder it was written in
    if path.suffix == ".csv":
        rows = list(csv.DictReader(io.StringIO(data.decode())))
        keep = [k for k in (rows[0] if rows else {}) if k not in HASH_COLUMNS]
        data = json.dumps([[r[k] for k in keep] for r in rows]).encode()
    return hashlib.sha256(data).hexdigest()


def manifest(folder: Path) -> dict[str, str]:
    out = {}
    for path in sorted(folder.rglob("*")):
        rel = path.relative_to(folder)
        if not path.is_file() or SKIP_DIRS & set(rel.parts) or path.name.endswith(".stamp.json") \
                or path.name.endswith("run.json") or path.suffix not in (".csv", ".json", ".md", ".png", ".yml"):
            continue
        out[rel.as_posix()] = digest(path, folder)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=ROOT / "results" / "invariants")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", type=Path, help="write the manifest here")
    group.add_argument("--against", type=Path, help="compare with this manifest")
    group.add_argument("--dirs", type=Path, nargs=2, metavar=("BEFORE", "AFTER"),
                       help="compare two work folders the jobs already wrote")
    args = parser.parse_args()
    if args.dirs is not None:
        before, after = (manifest(d) for d in args.dirs)
        report(before, after, str(args.dirs[0]))
    if args.against is not None and not args.against.is_file():
        parser.error(f"--against: no manifest at {args.against}")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    result: dict[str, str] = {}
    for name, argv in JOBS.items():
        out = args.work / name
        shutil.rmtree(out, ignore_errors=True)
        subprocess.run([sys.executable, "-m", "gfm_env.experiments.cli", *argv, "--out", str(out)], cwd=ROOT,
                       env=env, check=True, capture_output=True, timeout=1800)
        result.update({f"{name}/{k}": v for k, v in manifest(out).items()})
        print(f"{name}: {sum(1 for k in result if k.startswith(name + '/'))} files", flush=True)
    if args.save is not None:
        args.save.parent.mkdir(parents=True, exist_ok=True)
        args.save.write_text(json.dumps(result, indent=1))
        print(f"wrote {args.save}")
        return
    report(json.loads(args.against.read_text()), result, str(args.against))


def report(before: dict[str, str], result: dict[str, str], name: str) -> None:
    """Print the files that differ and exit 1 if any does."""
    differ = sorted(k for k in set(before) | set(result) if before.get(k) != result.get(k))
    for k in differ:
        print(f"differs: {k} ({'missing now' if k not in result else 'new' if k not in before else 'bytes'})")
    print(f"{len(result)} files, {len(differ)} differ from {name}")
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
