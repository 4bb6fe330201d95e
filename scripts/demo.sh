#!/usr/bin/env bash
# Installs swarmrt into .venv and runs the default demo.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh ml
. .venv/bin/activate
exec swarmrt demo "$@"
