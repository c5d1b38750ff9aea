#!/usr/bin/env bash
# Runs every test: the Rust workspace (unit, property, service and
# end-to-end tests), then the Python client's tests against real rummage
# processes, using the `rummage` binary the first step built.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
cd "$repo"

echo "== cargo test --workspace --locked"
cargo test --workspace --locked

echo "== Python client tests (real services on loopback)"
# The integration tests above built target/debug/rummage (with the same
# features, so no second build).
bin="$repo/target/debug/rummage"
[[ -x "$bin" ]] || cargo test --workspace --locked --no-run
RUMMAGE_BIN="$bin" bash clients/python/run_tests.sh
