#!/usr/bin/env bash
# Installs rummage-client (editable) with its test dependencies and runs its
# pytest suite, which starts real rummage processes on loopback.
#
#   bash clients/python/run_tests.sh            # from anywhere
#   RUMMAGE_BIN=/path/to/rummage bash clients/python/run_tests.sh
#
# Uses $RUMMAGE_BIN, else <repo>/target/release/rummage (built here with
# `cargo build --release --locked` if missing). Exits non-zero on any failure,
# including pytest's exit code 5 (no tests collected).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
py="${PYTHON:-python3}"

echo "== rummage-client: install (pip install -e clients/python[test])"
"$py" -m pip install --quiet --disable-pip-version-check -e "$here[test]"

if [[ -z "${RUMMAGE_BIN:-}" ]]; then
    if [[ ! -x "$repo/target/release/rummage" ]]; then
        echo "== building target/release/rummage"
        (cd "$repo" && cargo build --release --locked --bin rummage)
    fi
    export RUMMAGE_BIN="$repo/target/release/rummage"
fi
echo "== rummage binary: $RUMMAGE_BIN"

echo "== rummage-client: pytest"
cd "$here"
set +e
# Each test is bounded by its own timeouts; `timeout` bounds the whole run.
timeout --signal=TERM --kill-after=30 900 "$py" -m pytest -p no:cacheprovider -ra "$@" tests
rc=$?
set -e
if [[ $rc -eq 5 ]]; then
    echo "rummage-client: pytest collected no tests" >&2
    exit 1
fi
exit $rc
