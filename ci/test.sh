#!/usr/bin/env bash
# Sets up the machine and runs the whole test suite (the README's test command).
set -euo pipefail
cd "$(dirname "$0")/.."
source ci/setup.sh
cargo build --release --locked 2>/dev/null || cargo build --release
# Formatting (rustfmt.toml) and lints are part of the suite.
cargo fmt --check
cargo clippy --release --all-targets -- -D warnings
cargo test --release
bash ci/check_cases.sh
