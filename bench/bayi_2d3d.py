#!/usr/bin/env python3
"""Bayi gully: the 3D run over the reconstructed DEM (cases/bayi_3d.toml) against the 2D
section along its thalweg (cases/bayi_3d_section.toml), from their outputs.

Usage: bench/bayi_2d3d.py SECTION.nc THREE_D.nc

Both deposits are put on the thalweg's distance x (the thalweg runs east from easting
338,156 m, so x = easting - 338,156 in 3D) and compared by:
  - the toe: the largest x where the deposit is at least 2 dx thick (the 2D summary's
    measure; in 3D the thickest cell across the valley at each x, so a single thick
    cell sets it: read it with the quantiles);
  - x_01, x_50, x_95, x_99: the distances below which 1, 50, 95 and 99 % of the deposit lies
    (by area in 2D, by volume in 3D): threshold-free, and stray particles ahead of the
    flow move them little;
  - the largest deposit thickness and, in 3D, the deposit's width (cells thicker than
    dx) where it is widest.
Needs xarray (the CI's .venv).
"""
import sys

import numpy as np
import xarray as xr

X_ORIGIN = 338_156.0


def quantiles(x, w):
    c = np.cumsum(w) / np.sum(w)
    return [float(np.interp(q, c, x)) for q in (0.01, 0.5, 0.95, 0.99)]


def main(section, three):
    a = xr.open_dataset(section)
    b = xr.open_dataset(three)
    dx2, dx3 = a.attrs["dx_m"], b.attrs["dx_m"]
    x2 = a["distance"].values
    d2 = a["deposit_thickness"].values
    toe2 = x2[d2 >= 2 * dx2 - 1e-9].max() + 0.5 * (x2[1] - x2[0])
    q2 = quantiles(x2, d2)
    d3 = b["deposit_thickness"].values
    x3 = b["easting"].values - X_ORIGIN
    cell = abs(float(b["northing"][1] - b["northing"][0]))
    per_x = d3.sum(axis=0) * cell  # m^2 per unit x: the cross-section area of the deposit
    thick = d3.max(axis=0)
    toe3 = x3[thick >= 2 * dx3 - 1e-9].max() + 0.5 * (x3[1] - x3[0])
    q3 = quantiles(x3, per_x)
    width = ((d3 > dx3).sum(axis=0) * cell).max()
    t2, t3 = float(a["time"][-1]), float(b["time"][-1])
    print(f"| measure | 2D section (dx = {dx2:g} m, t = {t2:.0f} s) | 3D (dx = {dx3:g} m, t = {t3:.0f} s) | 3D - 2D |")
    print("|---|---|---|---|")
    print(f"| toe (2 dx thick), m | {toe2:.0f} | {toe3:.0f} | {toe3 - toe2:+.0f} |")
    for name, u, v in zip(["x_01", "x_50", "x_95", "x_99"], q2, q3):
        print(f"| {name} (of the deposit's area in 2D, volume in 3D), m | {u:.0f} | {v:.0f} | {v - u:+.0f} |")
    print(f"| largest deposit thickness, m | {d2.max():.1f} | {d3.max():.1f} | |")
    print(f"| widest deposit (cells > dx thick), m | - | {width:.0f} | |")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
