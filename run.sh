#!/usr/bin/env bash
# Run the main job on a fresh machine: creates .venv, installs the project, then runs the
# default scenario (the paper's spiral) and writes its outputs to runs/spiral/.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e .
export MPLBACKEND=Agg
exec .venv/bin/tasr-fil run spiral --out runs/spiral "$@"
