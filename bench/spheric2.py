#!/usr/bin/env python3
"""SPHERIC test 2 (Kleefsman et al. 2005): runout's 3D dam break against the measured
water heights, at several resolutions.

Usage: bench/spheric2.py [--dx 0.055,0.0367,0.0275] [--end 2.0] [--dir DIR]

For each dx it writes the scene of cases/spheric_test2.toml with every extent snapped
to the dx lattice (a tank, column or box side of a whole number of particles: the
lattice places wall and fluid particles at cell centres, so a side that is not a whole
number of dx would leave a gap or a squeeze at a wall), runs it with `runout run`, and
samples the water height at the four probes from the frames: the fluid volume over the
probe per unit area (particle volumes spread with a 2 dx tent along x and y) (the highest particle near the
probe, plus dx/2, as AQUAgpusph's sensor takes it, counts every droplet thrown above the
surface as water up to it: 0.3 m too high after the impacts at dx = 0.055 m).
The experiment is data/reference/spheric_test2_heights.csv.

Reported per dx and probe: the rms error over 0..end against the experiment
(interpolated at the frame times), the error of the first arrival (height > 2 cm) at
H3, H2 and H1, and wall time. Writes DIR/spheric2.csv (the table) and
DIR/heights_DX.csv (simulated heights per frame).

Needs xarray + netCDF4 (the CI's .venv).
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import time

import numpy as np
import xarray as xr

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TANK = (3.22, 1.0, 1.0)
COLUMN = (1.228, 0.55)
BOX = ((0.6635, 0.8245), (0.2985, 0.7015), 0.161)
PROBES = {"H1": 0.464, "H2": 0.960, "H3": 1.456, "H4": 2.606}


def snap(v, dx):
    return round(v / dx) * dx


def scene(dx, end, h_factor=None):
    lx, ly, lz = (snap(v, dx) for v in TANK)
    col_x, col_z = snap(COLUMN[0], dx), snap(COLUMN[1], dx)
    (bx0, bx1), (by0, by1), bz = BOX
    # The box keeps its place (its upstream face and the tank's centre line) with sides
    # of a whole number of dx; its particles fill it from its own corner.
    bl, bw, bh = (max(1, round(v / dx)) * dx for v in (bx1 - bx0, by1 - by0, bz))
    bx0 = bx1 - bl
    by0 = 0.5 * ly - 0.5 * bw
    g = lambda v: f"{v:.6g}"
    h_line = "" if h_factor is None else f"h_factor = {h_factor}\n"
    return f"""name = "spheric_test2"
description = "SPHERIC test 2 at dx = {dx} (bench/spheric2.py; extents snapped to the lattice)"
dim = 3
[fluid]
density = 1000.0
viscosity = 1.0e-3
[resolution]
dx = {dx}
{h_line}[time]
end = {end}
[output]
interval = 0.01
[[fluid_block]]
min = [{g(lx - col_x)}, 0.0, 0.0]
max = [{g(lx)}, {g(ly)}, {g(col_z)}]
[[box]]
min = [0.0, 0.0, 0.0]
max = [{g(lx)}, {g(ly)}, {g(lz)}]
[[wall]]
min = [{g(bx0)}, {g(by0)}, 0.0]
max = [{g(bx1)}, {g(by0 + bw)}, {g(bh)}]
""", ly


def heights(nc, dx, ly):
    ds = xr.open_dataset(nc)
    fluid = (ds["kind"] == 0).values
    out = {k: [] for k in PROBES}
    times = ds["time"].values
    lost_margin = 4 * dx
    for k in range(len(times)):
        f = ds.isel(time=k)
        x, y, z = (f[a].values[fluid] for a in "xyz")
        for name, px in PROBES.items():
            # The fluid volume over the probe per unit area, each particle's dx^3 spread
            # with a tent of half-width 2 dx along x and y (exact on a lattice): a depth
            # that droplets thrown above the surface hardly move (the highest particle
            # would count each of them as water up to it).
            s = 2 * dx
            w = np.clip(1 - np.abs(x - px) / s, 0, None) * np.clip(1 - np.abs(y - 0.5 * ly) / s, 0, None) / s**2
            out[name].append(float((w * (z > -lost_margin)).sum()) * dx**3)
    return times, {k: np.array(v) for k, v in out.items()}


def arrival(t, h, level=0.02):
    wet = np.nonzero(h > level)[0]
    return float(t[wet[0]]) if len(wet) else float("nan")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dx", default="0.055,0.0367,0.0275")
    ap.add_argument("--end", type=float, default=2.0)
    ap.add_argument("--dir", default="spheric2")
    ap.add_argument("--h-factor", type=float, help="resolution.h_factor (h/dx; absent: the scene default, 2)")
    ap.add_argument("--reuse", action="store_true", help="take the runs already in DIR (no new run)")
    args = ap.parse_args()
    os.makedirs(args.dir, exist_ok=True)
    lines = [l for l in open(os.path.join(ROOT, "data/reference/spheric_test2_heights.csv")) if not l.startswith("#")]
    head = lines[0].strip().split(",")
    data = np.array([[float(v) for v in l.split(",")] for l in lines[1:]])
    ref = {name: data[:, k] for k, name in enumerate(head)}
    rows = []
    for dx in [float(v) for v in args.dx.split(",")]:
        text, ly = scene(dx, args.end, args.h_factor)
        path = os.path.join(args.dir, f"spheric2_{dx}.toml")
        open(path, "w").write(text)
        nc = os.path.join(args.dir, f"spheric2_{dx}.nc")
        summary = os.path.join(args.dir, f"spheric2_{dx}.json")
        t0 = time.time()
        if not (args.reuse and os.path.exists(summary)):
            subprocess.run([os.path.join(ROOT, "target/release/runout"), "run", path, "-q", "--force", "--out", nc, "--summary", summary], check=True)
        wall = time.time() - t0
        s = json.load(open(summary))
        t, h = heights(nc, dx, ly)
        with open(os.path.join(args.dir, f"heights_{dx}.csv"), "w") as f:
            w = csv.writer(f)
            w.writerow(["t"] + list(PROBES))
            for k in range(len(t)):
                w.writerow([f"{t[k]:.4f}"] + [f"{h[p][k]:.4f}" for p in PROBES])
        row = {"dx": dx, "fluid": s["particles"]["fluid"], "wall": s["particles"]["wall"], "steps": s["steps"], "wall_s": round(wall, 1),
               "ppe_its": round(s["ppe"]["iterations_mean"], 2)}
        for p in PROBES:
            exp = np.interp(t, ref["t"], ref[p])
            row[f"{p}_rms_m"] = round(float(np.sqrt(np.mean((h[p] - exp) ** 2))), 4)
        for p in ["H3", "H2", "H1"]:
            row[f"{p}_arrival_err_s"] = round(arrival(t, h[p]) - arrival(ref["t"], ref[p]), 3)
        rows.append(row)
        print(json.dumps(row), flush=True)
    with open(os.path.join(args.dir, "spheric2.csv"), "w") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    sys.exit(main())
