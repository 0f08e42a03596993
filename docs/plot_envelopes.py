#!/usr/bin/env python3
"""Plots a runout output's gridded products along the profile with xarray alone:
bed and deposit surface, maximum flow depth, speed and pressure over the run.

Usage: plot_envelopes.py OUT.nc PNG   (needs xarray, netCDF4, matplotlib)
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

ds = xr.open_dataset(sys.argv[1])
last = ds.isel(time=-1)
d = ds["distance"]
fig, ax = plt.subplots(4, 1, figsize=(11, 9), sharex=True)
ax[0].plot(d, ds["bed_elevation"], "k", lw=1, label="bed")
ax[0].plot(d, last["surface_elevation"], "r", lw=1, label=f"deposit surface, t = {float(last.time):.0f} s")
if "pre_failure_x" in ds:
    ax[0].plot(ds["pre_failure_x"], ds["pre_failure_z"], "b", lw=1, label="pre-failure surface")
ax[0].set_ylabel("elevation (m)")
ax[0].legend(loc="upper right", fontsize=8)
ax[1].fill_between(d, 0, ds["max_flow_depth"], color="tab:blue", alpha=0.5, label="max flow depth")
ax[1].plot(d, ds["deposit_thickness"], "r", lw=1, label="deposit thickness")
ax[1].set_ylabel("m")
ax[1].legend(loc="upper right", fontsize=8)
ax[2].plot(d, ds["max_speed"], "tab:green", lw=1)
ax[2].set_ylabel("max speed (m/s)")
ax[3].plot(d, ds["max_pressure"] / 1e3, "tab:purple", lw=1)
ax[3].set_ylabel("max pressure (kPa)")
ax[3].set_xlabel("distance along the profile (m)")
fig.suptitle(f"{ds.attrs['scene_name']}: gridded products (xarray)")
fig.tight_layout()
fig.savefig(sys.argv[2], dpi=90)
print(f"wrote {sys.argv[2]}")
