#!/usr/bin/env bash
# The whole test suite: every Rust crate (unit, property, integration and end-to-end tests), the
# web client's type check and unit tests, and its browser tests in Chromium against the real
# server (plus the glTF validator, which the Rust tests drive through Node).
#
# PostgreSQL: set EKONTE_TEST_POSTGRES_URL to an admin URL (e.g.
# postgres://postgres:postgres@127.0.0.1:5432/postgres) and every storage and API test also runs
# on PostgreSQL, each in a database of its own. Without it they run on SQLite only (CI requires it).
# Browser tests need Debian's Chromium at /usr/bin/chromium (apt-get install chromium); without it
# they are skipped with a message, except when CI=true, where that is a failure.
set -euo pipefail
cd "$(dirname "$0")/.."

# Node packages the tests drive (installed from the lock files, never a downloaded browser).
for dir in web/tools/gltf-check web; do
  if [ -f "$dir/package-lock.json" ] && [ ! -d "$dir/node_modules" ]; then
    (cd "$dir" && npm ci --no-audit --no-fund --loglevel=error)
  fi
done

cargo test --workspace "$@"

echo "== web client: type check, unit tests, build, browser tests"
(cd web && npm test && npm run build)
# The server the browser tests start: the binary the Rust tests above built for their own end-to-end
# tests, with their features (a plain `cargo build` resolves the dependencies' features without the
# dev-dependencies and compiles some 40 crates again, three minutes on a slow host). This is a no-op
# after a full run and builds what a narrowed one (`scripts/test.sh -p ekonte-pose`) left out.
cargo test --workspace --no-run -q
(cd web && EKONTE_BIN="$PWD/../target/debug/ekonte" npm run e2e)
