#!/usr/bin/env bash
# Create .venv in the repository (if it is not there yet) and install mjforce into it,
# editable, with its test extra. Needs only Python >= 3.11 with pip and venv.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
# setuptools warns about editable installs in general; nothing to act on
PYTHONWARNINGS=ignore .venv/bin/python -m pip install --quiet --disable-pip-version-check -e ".[test]"
