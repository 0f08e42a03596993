#!/usr/bin/env bash
# Runs every shipped case for a few steps and checks its NetCDF output with xarray
# (ci/check_output.py): it opens without warnings, carries the CF attributes and units,
# and the run-out recomputed from the data equals the summary's (and, on the dam break,
# that docs/OUTPUT.md's recipe drops a torn frame: ci/check_torn.py). Then `runout solvers`
# runs every default option set on every case.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
for scene in cases/*.toml; do
  name=$(basename "$scene" .toml)
  target/release/runout run "$scene" -q --set time.end=0.04 --set output.interval=0.02 \
    --out "$dir/$name.nc" --summary "$dir/$name.json"
  .venv/bin/python ci/check_output.py "$dir/$name.nc" "$dir/$name.json"
  # The docs' xarray recipe drops a frame cut short by a kill.
  if [ "$name" = dam_break ]; then .venv/bin/python ci/check_torn.py "$dir/$name.nc"; fi
  # A DEM run's maps as GeoTIFFs: gdalinfo places each on the DEM's grid and CRS.
  if grep -q '^dem = ' "$scene"; then
    target/release/runout export "$dir/$name.nc" --geotiff "$dir/$name-tif" > /dev/null
    dem=$(sed -n 's/^dem = "\(.*\)"/\1/p' "$scene")
    want=$(gdalinfo -json "cases/$dem" | python3 -c 'import json,sys; d=json.load(sys.stdin); print(d["geoTransform"], d["size"], d["coordinateSystem"]["wkt"].split("ID[")[-1])')
    for tif in "$dir/$name-tif"/*.tif; do
      got=$(gdalinfo -json "$tif" | python3 -c 'import json,sys; d=json.load(sys.stdin); print(d["geoTransform"], d["size"], d["coordinateSystem"]["wkt"].split("ID[")[-1])')
      [ "$got" = "$want" ] || { echo "check_cases: $tif is placed at $got, the DEM at $want"; exit 1; }
    done
    echo "check_cases: $name: $(ls "$dir/$name-tif" | wc -l) GeoTIFFs on the DEM's grid and CRS ($want)"
  fi
  # Every solver option set of `runout solvers` runs on every case (2 steps each).
  target/release/runout solvers "$scene" --steps 2 --json > "$dir/$name-solvers.json"
  python3 - "$dir/$name-solvers.json" "$name" <<'PY'
import json, sys
rows = json.load(open(sys.argv[1]))
bad = [r for r in rows if r["error"] is not None]
if bad:
    sys.exit(f"runout solvers on {sys.argv[2]}: {bad}")
print(f"solvers: {sys.argv[2]}: {len(rows)} option sets converged: " + ", ".join(f"{r['ksp_type']}+{r['pc_type']} {r['iterations_mean']:.1f} its" for r in rows))
PY
done
