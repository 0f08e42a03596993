#!/usr/bin/env bash
# The long hard cases: the Wenjia gully for 20,000 steps with particle
# shifting on and off, each in its own process (PETSc is per process), in parallel, one
# core each. Over an hour on 2 cores; not part of ci/test.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
bash ci/setup.sh
cargo build --release --tests --quiet
mkdir -p target/long
pids=()
for name in wenjia_20000_steps_with_shifting wenjia_20000_steps_without_shifting; do
    RAYON_NUM_THREADS=1 cargo test --release --quiet --test hard_cases -- --ignored --exact "$name" --nocapture > "target/long/$name.log" 2>&1 &
    pids+=($!)
done
status=0
for pid in "${pids[@]}"; do wait "$pid" || status=1; done
grep -h "wenjia, shifting\|test result\|panicked" target/long/*.log
exit $status
