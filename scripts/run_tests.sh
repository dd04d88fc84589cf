#!/usr/bin/env bash
# Sets up everything (scripts/setup.sh) and runs the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
python=$(bash scripts/setup.sh | tail -n 1)
exec "$python" -m pytest "$@"
