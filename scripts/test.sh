#!/usr/bin/env bash
# The whole test suite: every Rust crate (unit, property, integration and end-to-end tests) and the
# Node-driven checks (glTF validator; the web client's type check and tests once it exists).
#
# PostgreSQL: set EKONTE_TEST_POSTGRES_URL to an admin URL (e.g.
# postgres://postgres:postgres@127.0.0.1:5432/postgres) and every storage and API test also runs
# on PostgreSQL, each in a database of its own. Without it they run on SQLite only (CI requires it).
set -euo pipefail
cd "$(dirname "$0")/.."

# Node packages the tests drive (installed from the lock files, never a downloaded browser).
for dir in web/tools/gltf-check web; do
  if [ -f "$dir/package-lock.json" ] && [ ! -d "$dir/node_modules" ]; then
    (cd "$dir" && npm ci --no-audit --no-fund --loglevel=error)
  fi
done

cargo test --workspace "$@"

if [ -f web/package.json ] && grep -q '"test"' web/package.json; then
  (cd web && npm test)
fi
