#!/usr/bin/env python3
"""Builds cases/dem_valley: a synthetic valley DEM and its release polygon and thalweg.

A debris-flow gully in miniature, placed in WGS 84 / UTM zone 48N (EPSG:32648) near
Longchi, Sichuan (the Bayi gully's area), so that the files open on the right place of
a map. The valley runs east (+x) down a concave long profile and opens onto a fan:

    bed(u)     = 30 exp(-u / 60)                      u = x - X0, 0..200 m
    banks(u,v) = 0.012 max(0.2, 1 - u / 140) v^2      v = y - YC, -30..30 m
    z          = Z0 + bed(u) + banks(u, v)

so the channel falls from 27 degrees at the top to 1 degree at the foot of the fan, between banks
of up to 36 degrees. Cells are 2 m, 100 x 30 of them. The release is a 24 x 14 m rectangle across the
channel near the top; the thalweg follows v = 0. Both vector files are GeoJSON in
WGS 84 longitude/latitude (RFC 7946), as a GIS user draws them, so runout reprojects
them onto the DEM. observed_deposit.geojson is a polygon on the fan, in the DEM's UTM
coordinates (its CRS declared in the file), drawn for docs/GUIDE.md's calibration step:
the valley is synthetic, so this "observed" deposit is made up, not a survey and not a
runout result.

Needs GDAL's command-line tools (gdal-bin): gdal_translate and gdaltransform.
Run from anywhere; writes valley.tif, release.geojson, thalweg.geojson and
observed_deposit.geojson beside itself.
"""
import json
import math
import os
import subprocess
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
EPSG = 32648
X0, YC, Z0 = 334_000.0, 3_442_000.0, 1_000.0
CELL = 2.0
LENGTH, HALF_WIDTH = 200.0, 30.0


def elevation(x, y):
    u, v = x - X0, y - YC
    return Z0 + 30.0 * math.exp(-u / 60.0) + 0.012 * max(0.2, 1.0 - u / 140.0) * v * v


def to_lonlat(points):
    text = "\n".join(f"{x} {y}" for x, y in points) + "\n"
    out = subprocess.run(
        ["gdaltransform", "-s_srs", f"EPSG:{EPSG}", "-t_srs", "EPSG:4326", "-output_xy"],
        input=text, capture_output=True, text=True, check=True,
    ).stdout
    # gdaltransform works in the traditional GIS order: longitude, latitude.
    pairs = [tuple(float(c) for c in line.split()[:2]) for line in out.strip().splitlines()]
    return [[round(lon, 9), round(lat, 9)] for lon, lat in pairs]


def geojson(path, geometry, name, crs=None):
    doc = {"type": "FeatureCollection", "name": name,
           "features": [{"type": "Feature", "properties": {"name": name}, "geometry": geometry}]}
    if crs is not None:
        doc["crs"] = {"type": "name", "properties": {"name": f"urn:ogc:def:crs:EPSG::{crs}"}}
    with open(path, "w") as f:
        json.dump(doc, f)
        f.write("\n")


def main():
    ncols, nrows = int(LENGTH / CELL), int(2 * HALF_WIDTH / CELL)
    xll, yll = X0, YC - HALF_WIDTH
    with tempfile.TemporaryDirectory() as tmp:
        asc = os.path.join(tmp, "valley.asc")
        with open(asc, "w") as f:
            f.write(f"ncols {ncols}\nnrows {nrows}\nxllcorner {xll}\nyllcorner {yll}\ncellsize {CELL}\nNODATA_value -9999\n")
            for r in range(nrows):
                y = yll + (nrows - r - 0.5) * CELL
                f.write(" ".join(f"{elevation(xll + (c + 0.5) * CELL, y):.3f}" for c in range(ncols)) + "\n")
        tif = os.path.join(HERE, "valley.tif")
        if os.path.exists(tif):
            os.remove(tif)
        subprocess.run(["gdal_translate", "-q", "-a_srs", f"EPSG:{EPSG}", "-ot", "Float32",
                        "-co", "COMPRESS=DEFLATE", asc, tif], check=True)
    ring = [(X0 + 10, YC - 7), (X0 + 34, YC - 7), (X0 + 34, YC + 7), (X0 + 10, YC + 7), (X0 + 10, YC - 7)]
    geojson(os.path.join(HERE, "release.geojson"), {"type": "Polygon", "coordinates": [to_lonlat(ring)]}, "release")
    line = [(X0 + 2 + k * 49.0, YC) for k in range(5)]
    geojson(os.path.join(HERE, "thalweg.geojson"), {"type": "LineString", "coordinates": to_lonlat(line)}, "thalweg")
    fan = [(X0 + 52, YC - 10), (X0 + 98, YC - 8), (X0 + 102, YC), (X0 + 98, YC + 8), (X0 + 52, YC + 10), (X0 + 46, YC),
           (X0 + 52, YC - 10)]
    geojson(os.path.join(HERE, "observed_deposit.geojson"), {"type": "Polygon", "coordinates": [[list(p) for p in fan]]},
            "observed_deposit", crs=EPSG)


if __name__ == "__main__":
    main()
