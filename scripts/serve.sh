#!/usr/bin/env bash
# Builds everything (the web client, then the server in release mode) and starts the server on
# SQLite (`ekonte.db` here) with the built-in motion library. Extra arguments go to `ekonte serve`
# (e.g. `scripts/serve.sh --bind 0.0.0.0:8080`).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -d web/node_modules ]; then
  (cd web && npm ci --no-audit --no-fund --loglevel=error)
fi
(cd web && npm run build)
exec cargo run --release -p ekonte -- serve "$@"
