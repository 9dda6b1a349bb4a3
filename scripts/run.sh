#!/usr/bin/env bash
# Set everything up, then run mjforce's main job. Extra arguments go to that command.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/mjforce validate-model "$@"
