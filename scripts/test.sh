#!/usr/bin/env bash
# Installs swarmrt with dev extras into .venv and runs the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh dev,ml
. .venv/bin/activate
exec python -m pytest -q "$@"
