#!/usr/bin/env bash
# Create .venv in the repository (if it is not there yet) and install mjforce into it, editable,
# with the exact versions of constraints.txt (MJFORCE_UNCONSTRAINED=1: the newest allowed by
# pyproject.toml, to upgrade deliberately). Extras as arguments: `setup.sh test` for the test
# extra. Nothing is reinstalled when pyproject.toml, constraints.txt and the extras are as at
# the last install (a stamp in .venv). Needs only Python >= 3.11 with pip and venv.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
EXTRAS=$(IFS=,; echo "$*")
WANT=$( { cat pyproject.toml constraints.txt; echo "extras=$EXTRAS unconstrained=${MJFORCE_UNCONSTRAINED:-0}"; } | sha256sum | cut -d' ' -f1)
STAMP=.venv/.mjforce-setup
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$WANT" ] && .venv/bin/python -c "import mjforce" 2>/dev/null; then
    exit 0  # up to date: no pip at all
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
CONSTRAINTS=(-c constraints.txt)
if [ "${MJFORCE_UNCONSTRAINED:-0}" = "1" ]; then
    CONSTRAINTS=()
fi
TARGET="."
if [ -n "$EXTRAS" ]; then
    TARGET=".[$EXTRAS]"
fi
# setuptools warns about editable installs in general; nothing to act on
PYTHONWARNINGS=ignore .venv/bin/python -m pip install --quiet --disable-pip-version-check "${CONSTRAINTS[@]}" -e "$TARGET"
echo "$WANT" > "$STAMP"
