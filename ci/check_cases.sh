#!/usr/bin/env bash
# Runs every shipped case for a few steps and checks its NetCDF output with xarray
# (ci/check_output.py): it opens without warnings, carries the CF attributes and units,
# and the run-out recomputed from the data equals the summary's.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
for scene in cases/*.toml; do
  name=$(basename "$scene" .toml)
  target/release/runout run "$scene" -q --set time.end=0.04 --set output.interval=0.02 \
    --out "$dir/$name.nc" --summary "$dir/$name.json"
  .venv/bin/python ci/check_output.py "$dir/$name.nc" "$dir/$name.json"
done
