#!/usr/bin/env bash
# Create .venv and install gfm_env with its dev tools. torch is pinned to the CPU build
# (constraints.txt); a bare "torch" requirement would pull a multi-GB CUDA build. Ray (the
# cluster executor and gfm-env tune) is pinned there too.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
extra=()
[ -d /opt/wheels ] && extra+=(--find-links /opt/wheels)
.venv/bin/python -m pip install -q "${extra[@]}" -c constraints.txt torch==2.13.0
.venv/bin/python -m pip install -q "${extra[@]}" -c constraints.txt -e ".[dev,zoo,ray]"
