#!/usr/bin/env bash
# Set everything up, then run the linter and the whole test suite (slow cases included) on two
# worker processes (pytest-xdist: a first run compiles its kernels on both cores at once; -n 0
# after the command runs it in one process, and any pytest option goes through).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh test
.venv/bin/ruff check .
exec .venv/bin/python -m pytest -n 2 "$@"
