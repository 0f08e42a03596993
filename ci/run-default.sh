#!/usr/bin/env bash
# Sets up the machine and runs the built-in default scene (the README's first command).
set -euo pipefail
cd "$(dirname "$0")/.."
source ci/setup.sh
mkdir -p out
cargo run --release -- run --out out/default.nc --summary out/default.json --force "$@"
