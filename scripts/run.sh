#!/usr/bin/env bash
# Set everything up, then run the main job: the paper's two schemes compared
# (mjforce compare paper). Extra arguments go to that command, e.g. --out DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/mjforce compare paper "$@"
