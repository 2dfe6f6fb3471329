#!/usr/bin/env bash
# Set everything up, fly the default emulator mission, and review its log.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
status=0
.venv/bin/fp-emulator run missions/default.toml --out logs "$@" || status=$?
if [ -f logs/default.mcap ]; then
  .venv/bin/fp-flight review logs/default.mcap --out logs/review
fi
exit "$status"
