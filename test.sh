#!/usr/bin/env bash
# Run the test suite on a fresh machine: creates .venv, installs the project with its
# development dependencies, then runs pytest on 2 workers.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[dev]"
export MPLBACKEND=Agg
exec .venv/bin/python -m pytest -n 2 "$@"
