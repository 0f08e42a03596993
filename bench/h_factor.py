#!/usr/bin/env python3
"""What the smoothing length costs and buys in 3D: the 3D checks of tests/three_d.rs run
at several h/dx (resolution.h_factor), each reported with its error and its cost.

Usage: bench/h_factor.py [--h 2.0,1.5,1.3] [--checks slope,channel,hydrostatic] [--dir DIR]

- slope: a Bingham layer 0.1 m deep on a 30-degree slope at dx = 1 cm, basal stress
  2 tau_y (tests/three_d.rs): the plug's mean speed at t = 1.5 s against the exact
  rho g sin(theta) d^2 / (2 eta) = 0.613 m/s; and at 0.8 tau_y the largest speed at 1 s
  (it must rest).
- channel: cases/dam_break_channel_3d.toml (Martin & Moyce, a = 0.1 m, dx = 5 mm): the
  front Z = x / a at T = t sqrt(g / a) = 1 ... 3 against Martin & Moyce's measured front
  (data/reference/martin_moyce_1952_n1_front.csv) and against the 2D run at h = 2 dx.
- hydrostatic: cases/hydrostatic_3d.toml: the L2 error of the pressure deeper than 2 dx
  against rho g depth, and the largest speed at 1.5 s over sqrt(g H).

SPHERIC test 2 has its own script (bench/spheric2.py --h-factor). Each run is one
`runout run` on this machine's cores; the cost is the run's wall time, its steps and its
seconds per particle-step. Writes DIR/h_factor.json. Needs xarray + netCDF4 (.venv).
"""
import argparse
import json
import os
import subprocess
import time

import numpy as np
import xarray as xr

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUNOUT = os.path.join(ROOT, "target/release/runout")
G = 9.81


def run(scene, name, h, d):
    nc = os.path.join(d, f"{name}_h{h}.nc")
    js = os.path.join(d, f"{name}_h{h}.json")
    t0 = time.time()
    subprocess.run([RUNOUT, "run", scene, "-q", "--force", "--out", nc, "--summary", js, "--set", f"resolution.h_factor={h}"], check=True)
    wall = time.time() - t0
    s = json.load(open(js))
    n = s["particles"]["fluid"] + s["particles"]["wall"]
    return nc, {"fluid": s["particles"]["fluid"], "wall": s["particles"]["wall"], "steps": s["steps"], "wall_s": round(wall, 1),
                "us_per_particle_step": round(1e6 * wall / (n * s["steps"]), 2)}


def slope_scene(d, tau_y, end):
    text = f"""name = "bingham_slope_3d"
dim = 3
gravity = [4.905, 0.0, -8.4957]
[fluid]
density = 1000.0
[fluid.rheology]
model = "bingham"
viscosity = 10.0
yield_stress = {tau_y}
eta_max = 1.0e8
[resolution]
dx = 0.01
[time]
end = {end}
cfl = 0.1
dt_max = 0.002
[output]
interval = 0.1
[periodic]
x = [0.0, 0.2]
y = [0.0, 0.08]
[[fluid_block]]
min = [0.0, 0.0, 0.0]
max = [0.2, 0.08, 0.1]
[[box]]
min = [0.0, 0.0, 0.0]
max = [0.2, 0.08, 0.3]
sides = ["bottom"]
"""
    path = os.path.join(d, f"slope_{tau_y:.0f}.toml")
    open(path, "w").write(text)
    return path


def last(nc, *names):
    """The last frame's fluid values of each variable."""
    with xr.open_dataset(nc) as ds:
        fluid = ds["kind"].values == 0
        return [ds[n].isel(time=-1).values[fluid] for n in names]


def slope(h, d):
    drive = 1000.0 * 4.905 * 0.1
    tau_y = drive / 2.0
    depth = 0.1 - tau_y / (1000.0 * 4.905)
    exact = 1000.0 * 4.905 * depth**2 / 20.0
    nc, cost = run(slope_scene(d, tau_y, 1.5), "slope_flow", h, d)
    z, u = last(nc, "z", "u")
    plug = float(u[z > 0.06].mean())
    nc, _ = run(slope_scene(d, drive / 0.8, 1.0), "slope_rest", h, d)
    u, v, w = last(nc, "u", "v", "w")
    rest = float(np.max(np.sqrt(u**2 + v**2 + w**2)))
    return {"plug_m_s": round(plug, 4), "exact_m_s": round(exact, 4), "plug_error_pct": round(100 * (plug - exact) / exact, 1),
            "rest_max_speed_m_s": float(f"{rest:.2e}"), **cost}


def fronts(nc, a, at):
    with xr.open_dataset(nc) as ds:
        t = ds["time"].values
        f = ds["front"].values
    return [float(np.interp(T * np.sqrt(a / G), t, f) / a) for T in at]


def channel(h, d):
    a, at = 0.1, [1.0, 1.5, 2.0, 2.5, 3.0]
    ref = np.loadtxt(os.path.join(ROOT, "data/reference/martin_moyce_1952_n1_front.csv"), delimiter=",", comments="#", skiprows=4)
    mm = [float(np.interp(T, ref[:, 0], ref[:, 1])) for T in at]
    nc2 = os.path.join(d, "channel_2d.nc")
    if not os.path.exists(nc2):
        run(os.path.join(ROOT, "cases/dam_break.toml"), "channel_2d", 2.0, d)
        os.replace(os.path.join(d, "channel_2d_h2.0.nc"), nc2)
    z2 = fronts(nc2, a, at)
    nc, cost = run(os.path.join(ROOT, "cases/dam_break_channel_3d.toml"), "channel", h, d)
    z3 = fronts(nc, a, at)
    return {"T": at, "Z_3d": [round(z, 3) for z in z3], "Z_2d_h2": [round(z, 3) for z in z2], "Z_martin_moyce": [round(z, 3) for z in mm],
            "max_vs_2d_pct": round(max(100 * abs(p - q) / q for p, q in zip(z3, z2)), 2),
            "rms_vs_experiment": round(float(np.sqrt(np.mean([(p - q) ** 2 for p, q in zip(z3, mm)]))), 3), **cost}


def hydrostatic(h, d):
    nc, cost = run(os.path.join(ROOT, "cases/hydrostatic_3d.toml"), "hydrostatic", h, d)
    z, p, u, v, w = last(nc, "z", "pressure", "u", "v", "w")
    dx = 0.02
    depth = 0.32 - z
    deep = depth > 2 * dx
    exact = 1000.0 * G * depth[deep]
    l2 = float(np.sqrt(np.sum((p[deep] - exact) ** 2) / np.sum(exact**2)))
    speed = float(np.max(np.sqrt(u**2 + v**2 + w**2)))
    return {"pressure_l2_pct": round(100 * l2, 2), "max_speed_over_sqrt_gH": float(f"{speed / np.sqrt(G * 0.32):.2e}"), **cost}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--h", default="2.0,1.5,1.3")
    ap.add_argument("--checks", default="slope,channel,hydrostatic")
    ap.add_argument("--dir", default="h_factor")
    args = ap.parse_args()
    os.makedirs(args.dir, exist_ok=True)
    checks = {"slope": slope, "channel": channel, "hydrostatic": hydrostatic}
    out = []
    for name in args.checks.split(","):
        for h in [float(v) for v in args.h.split(",")]:
            row = {"check": name, "h_factor": h, **checks[name](h, args.dir)}
            print(json.dumps(row), flush=True)
            out.append(row)
    json.dump(out, open(os.path.join(args.dir, "h_factor.json"), "w"), indent=1)


if __name__ == "__main__":
    main()
