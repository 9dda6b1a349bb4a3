#!/usr/bin/env bash
# Set everything up, then run the whole test suite (slow cases included) and the linter.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh test
.venv/bin/ruff check .
exec .venv/bin/python -m pytest "$@"
