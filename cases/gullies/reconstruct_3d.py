#!/usr/bin/env python3
"""Reconstructs the Bayi gully in 3D: post- and pre-failure DEMs, the release outline and
the thalweg, for cases/bayi_3d.toml.

Built from the same seed facts as the 2D reconstruction (reconstruct.py: the 4.5 km
main channel, the mouth at 850 m, the peak at 2,456 m, the mean gradient 37.67 %, about
200 x 10^4 m^3 mobilised) and the same long profile: the valley floor along the
thalweg is reconstruct.py's bed(x), so `runout profile` along the thalweg gives back the
2D scene's bed. What 3D adds is ASSUMED, not surveyed:
  - a channel with a 40 m flat floor and banks rising at 0.6 (31 degrees) on both sides,
    down to the mouth; beyond it the floor widens over 200 m to the Longxi valley's, 160 m
    between banks at 0.4 (22 degrees), so the flow leaves the gully onto a floor four
    times as wide, where it can spread (a first version with banks flattening to 0.03
    let the fan spread past the DEM's 300 m width and off its sides);
  - the loose deposit as the 2D lens over x = 1,300..2,800 m times a cross-channel shape
    (1 - (v / 30 m)^8)^(1/2), scaled to 2.0 x 10^6 m^3 (the seed's 200 x 10^4 m^3);
  - placed in WGS 84 / UTM 48N (EPSG:32648) with the thalweg running east from
    (337,000, 3,440,000), near Longchi: a real map frame, not the gully's surveyed
    position or orientation.
The DEMs have 10 m cells over x = 1,150..6,470 m and 300 m across: the 2D profile's
span and 1 km more of valley floor, for the 3D flow runs past the 2D one's end (a first
version ending where the 2D profile does lost a fifth of the flow over its end).
Writes bayi_3d/{post.tif, pre.tif, release.geojson, thalweg.geojson}. Needs GDAL's
command-line tools (gdal_translate, gdaltransform). Run from this folder.
"""
import json
import math
import os
import subprocess
import tempfile

import reconstruct

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "bayi_3d")
EPSG = 32648
E0, N0 = 337_000.0, 3_440_000.0
CELL = 10.0
X0, X1 = 1150.0, 6470.0
HALF = 150.0
FLOOR, BANK, LENS_HALF, VOLUME = 40.0, 0.6, 30.0, 2.0e6
VALLEY_FLOOR, VALLEY_BANK = 160.0, 0.4

Z_P, Z_M, GRAD = 2456.0, 850.0, 0.3767
L = (Z_P - Z_M) / GRAD
GULLY = reconstruct.concave(Z_P, Z_M, L, 2.5)


def bed(x):
    return GULLY(x) if x <= L else Z_M - 0.02 * (x - L)


def floor_and_bank(x):
    """The floor's width and the banks' slope: the gully's down to the mouth, then over
    200 m the Longxi valley's (a 160 m floor between banks at 0.4)."""
    f = 0.0 if x <= L else min(1.0, (x - L) / 200.0)
    return FLOOR + f * (VALLEY_FLOOR - FLOOR), BANK + f * (VALLEY_BANK - BANK)


def post(x, v):
    floor, bank = floor_and_bank(x)
    return bed(x) + bank * max(0.0, abs(v) - 0.5 * floor)


def lens_shape(x, v):
    return reconstruct.lens(x, 1300.0, 2800.0) * (max(0.0, 1.0 - (v / LENS_HALF) ** 8) ** 0.5)


def grid(f, path, nc, nr):
    with tempfile.TemporaryDirectory() as tmp:
        asc = os.path.join(tmp, "g.asc")
        with open(asc, "w") as out:
            out.write(f"ncols {nc}\nnrows {nr}\nxllcorner {E0 + X0}\nyllcorner {N0 - HALF}\ncellsize {CELL}\nNODATA_value -9999\n")
            for r in range(nr):
                v = HALF - (r + 0.5) * CELL
                out.write(" ".join(f"{f(X0 + (c + 0.5) * CELL, v):.3f}" for c in range(nc)) + "\n")
        if os.path.exists(path):
            os.remove(path)
        subprocess.run(["gdal_translate", "-q", "-a_srs", f"EPSG:{EPSG}", "-ot", "Float32", "-co", "COMPRESS=DEFLATE", asc, path], check=True)


def to_lonlat(points):
    text = "\n".join(f"{x} {y}" for x, y in points) + "\n"
    out = subprocess.run(["gdaltransform", "-s_srs", f"EPSG:{EPSG}", "-t_srs", "EPSG:4326", "-output_xy"],
                         input=text, capture_output=True, text=True, check=True).stdout
    return [[round(float(a), 9), round(float(b), 9)] for a, b in (l.split()[:2] for l in out.strip().splitlines())]


def geojson(path, geometry, name):
    with open(path, "w") as f:
        json.dump({"type": "FeatureCollection", "name": name,
                   "features": [{"type": "Feature", "properties": {"name": name}, "geometry": geometry}]}, f)
        f.write("\n")


def main():
    os.makedirs(OUT, exist_ok=True)
    nc, nr = int(round((X1 - X0) / CELL)), int(round(2 * HALF / CELL))
    # Scale the lens to the volume on the DEM's own cells (what the run releases).
    raw = sum(lens_shape(X0 + (c + 0.5) * CELL, HALF - (r + 0.5) * CELL) for c in range(nc) for r in range(nr)) * CELL * CELL
    scale = VOLUME / raw
    grid(post, os.path.join(OUT, "post.tif"), nc, nr)
    grid(lambda x, v: post(x, v) + scale * lens_shape(x, v), os.path.join(OUT, "pre.tif"), nc, nr)
    ring = [(1290.0, -LENS_HALF - 5), (2810.0, -LENS_HALF - 5), (2810.0, LENS_HALF + 5), (1290.0, LENS_HALF + 5), (1290.0, -LENS_HALF - 5)]
    geojson(os.path.join(OUT, "release.geojson"),
            {"type": "Polygon", "coordinates": [to_lonlat([(E0 + x, N0 + v) for x, v in ring])]}, "release")
    line = [(E0 + x, N0) for x in (X0 + 6.0, 2000.0, 3000.0, 4000.0, X1 - 6.0)]
    geojson(os.path.join(OUT, "thalweg.geojson"), {"type": "LineString", "coordinates": to_lonlat(line)}, "thalweg")
    print(f"Bayi 3D: {nc} x {nr} cells of {CELL} m, lens scaled by {scale:.2f} m (max thickness {scale:.1f} m) to {VOLUME:.3g} m^3")


if __name__ == "__main__":
    main()
