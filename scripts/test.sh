#!/usr/bin/env bash
# The whole test suite. Installs what the tests need (Debian packages, the pinned Python peers) idempotently,
# then checks formatting, lints and import cycles between files, and runs every test of the workspace.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
LEG_PYTHON="$(bash scripts/setup-test-env.sh | tail -n 1)"
export LEG_PYTHON
echo "test: Python peers at $LEG_PYTHON"
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --quiet -- -D warnings
python3 scripts/check-import-cycles.py --self-test
python3 scripts/check-import-cycles.py .
cargo test --workspace --no-fail-fast
