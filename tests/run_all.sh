#!/usr/bin/env bash
# Runs every test: the Rust workspace (unit, property, service and
# end-to-end tests), then the Python client's tests against real rummage
# processes (built by the first step).
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
cd "$repo"

echo "== cargo test --workspace --locked"
cargo test --workspace --locked

echo "== Python client tests (real services on loopback)"
cargo build --locked --bin rummage
RUMMAGE_BIN="$repo/target/debug/rummage" bash clients/python/run_tests.sh
