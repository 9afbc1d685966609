"""Size and shape of the package: lines per folder, the longest functions, the widest signatures.

Counts non-blank lines of ``gfm_env/`` and ``gfm_env/experiments/`` and, from the syntax
trees, the longest functions (lines from ``def`` to the end of the body) and the ones
with the most parameters. Usage::

    python scripts/code_metrics.py [--root PATH] [--top 5]
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def lines(folder: Path, recursive: bool = True) -> int:
    files = folder.rglob("*.py") if recursive else folder.glob("*.py")
    return sum(sum(1 for line in f.read_text().splitlines() if line.strip()) for f in files)


def functions(root: Path) -> list[tuple[int, int, str]]:
    """(length, parameters, 'path:name') of every function of the package."""
    out = []
    for path in sorted((root / "gfm_env").rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                a = node.args
                n = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + bool(a.vararg) + bool(a.kwarg)
                if a.args and a.args[0].arg in ("self", "cls"):
                    n -= 1
                out.append((node.end_lineno - node.lineno + 1, n, f"{path.relative_to(root)}:{node.name}"))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=ROOT, help="the checkout to measure")
    parser.add_argument("--top", type=int, default=5)
    args = parser.parse_args()
    if not (args.root / "gfm_env").is_dir():
        parser.error(f"--root: {args.root} has no gfm_env/ folder")
    if args.top < 1:
        parser.error(f"--top must be a positive integer, got {args.top}")
    print(f"gfm_env/: {lines(args.root / 'gfm_env'):,} lines; gfm_env/experiments/: "
          f"{lines(args.root / 'gfm_env' / 'experiments'):,} lines (non-blank)")
    found = functions(args.root)
    print("longest functions:", "; ".join(f"{name} {n} lines ({p} parameters)"
                                          for n, p, name in sorted(found, reverse=True)[:args.top]))
    print("most parameters:", "; ".join(f"{name} {p} ({n} lines)"
                                        for n, p, name in sorted(found, key=lambda f: (-f[1], -f[0]))[:args.top]))


if __name__ == "__main__":
    main()
