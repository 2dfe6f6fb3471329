#!/usr/bin/env bash
# Set everything up, then fly the default emulator mission and review its log.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/fp-emulator run missions/default.toml --out logs "$@"
