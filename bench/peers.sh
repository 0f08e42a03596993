#!/usr/bin/env bash
# runout beside SPlisHSPlasH and PySPH on a 2D dam break (see bench/peers.py).
# Installs the peers into .venv-peers (PySPH builds from source: several minutes the
# first time), builds runout, and prints one table. Arguments go to bench/peers.py,
# e.g. bash bench/peers.sh --sizes 5000 --time 0.2. Takes about 20 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv-peers/bin/splash ] || [ ! -x .venv-peers/bin/pysph ]; then
    python3 -m venv .venv-peers
    .venv-peers/bin/pip install -q pysplishsplash pysph scipy netCDF4 matplotlib
fi
cargo build --release --quiet
exec .venv-peers/bin/python bench/peers.py "$@"
