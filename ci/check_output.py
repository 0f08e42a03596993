#!/usr/bin/env python3
"""Checks a runout NetCDF output the way an xarray or GIS user meets it.

Usage: check_output.py OUT.nc SUMMARY.json

Opens the file with xarray with every warning an error, checks the dimensions, the
CF attributes and the units, and recomputes the run-out from the data alone: the
front (largest x of a fluid particle still in the domain) and the deposit toe (the
largest distance where the gridded flow depth is at least 2 dx), which must equal the
summary's `runout_m` and `deposit_toe_m` (over a DEM: the summary's map figures equal the maps').
"""
import json
import sys
import warnings

import numpy as np
import xarray as xr

warnings.simplefilter("error")


def fail(msg):
    print(f"check_output: FAIL: {msg}")
    sys.exit(1)


def main(nc, summary_path):
    ds = xr.open_dataset(nc)
    with open(summary_path) as f:
        summary = json.load(f)
    for attr in ["Conventions", "title", "source", "history", "references", "scene", "petsc_options"]:
        if attr not in ds.attrs:
            fail(f"global attribute {attr} missing")
    if ds.attrs["Conventions"] != "CF-1.8":
        fail(f"Conventions = {ds.attrs['Conventions']}")
    if "git" not in ds.attrs["source"]:
        fail(f"source has no git revision: {ds.attrs['source']}")
    maps = "easting" in ds.sizes
    for dim in ["time", "particle"] + (["northing", "easting"] if maps else ["distance"]):
        if dim not in ds.sizes:
            fail(f"dimension {dim} missing")
    # `time` is the coordinate of the frames: seconds since the start of the run.
    t = ds["time"]
    if "time" not in ds.coords or t.attrs.get("units") != "s" or t.attrs.get("axis") != "T" or t.attrs.get("standard_name") != "time":
        fail(f"time is not a CF time coordinate in s: {t.attrs}")
    if not np.all(np.diff(t.values) > 0) or t.values[0] != 0.0:
        fail("frame times do not start at 0 and increase")
    for name, var in ds.variables.items():
        if name == "crs":
            continue
        if "units" not in var.attrs:
            fail(f"{name} has no units")
        if "long_name" not in var.attrs and "standard_name" not in var.attrs:
            fail(f"{name} has neither long_name nor standard_name")
    # A 3D output (dim = 3) adds y and v, and its energies are whole, not per metre.
    three_d = "y" in ds.variables
    expected = {"x": "m", "z": "m", "u": "m s-1", "w": "m s-1", "pressure": "Pa", "density": "kg m-3",
                "flow_depth": "m", "max_speed": "m s-1", "max_pressure": "Pa", "kinetic_energy": "J m-1"}
    if three_d:
        expected.update({"y": "m", "v": "m s-1", "kinetic_energy": "J"})
    for name, units in expected.items():
        if ds[name].attrs.get("units") != units:
            fail(f"{name} units {ds[name].attrs.get('units')!r}, expected {units!r}")
    grid_dims = ("time", "northing", "easting") if maps else ("time", "distance")
    if ds["x"].dims != ("time", "particle") or ds["flow_depth"].dims != grid_dims:
        fail(f"frame variables are not on (time, particle) / {grid_dims}")
    if ds["x"].encoding.get("zlib") is not True or ds["x"].encoding.get("shuffle") is not True:
        fail(f"x is not deflate+shuffle compressed: {ds['x'].encoding}")

    # The run-out from the data alone.
    last = ds.isel(time=-1)
    fluid = (ds["kind"] == 0).values
    x = last["x"].values[fluid]
    u = last["u"].values[fluid]
    w = last["w"].values[fluid]
    z = last["z"].values[fluid]
    walls = ds.isel(time=0)
    wx = walls["x"].values[~fluid]
    wz = walls["z"].values[~fluid]
    margin = 2.0 * ds.attrs["dx_m"] * ds.attrs["h_over_dx"]
    in_domain = (x >= wx.min() - margin) & (x <= wx.max() + margin) & (z >= wz.min() - margin)
    front = x[in_domain].max()
    if not np.all(np.isfinite(x)) or np.abs(np.hypot(u, w)).max() > 1e3:
        fail("non-finite or absurd fluid state in the last frame")
    if maps:
        # Over a DEM the figures along x (an easting) are left out; the maps' are given.
        for key in ["runout_m", "travel_m", "deposit_toe_m", "toe_travel_m", "along_x"]:
            if key in summary:
                fail(f"a DEM run's summary carries {key}, a figure along easting")
        check_maps(ds, summary, nc)
        print(f"check_output: OK: {nc}: {ds.sizes['time']} frames, {int(fluid.sum())} fluid particles; "
              f"the summary's map figures equal the maps'; maps {ds.sizes['easting']} x {ds.sizes['northing']} on the DEM's grid")
        return
    if abs(front - summary["runout_m"]) > 1e-9:
        fail(f"front from the data {front} != summary runout_m {summary['runout_m']}")
    depth = last["flow_depth"].values
    thick = np.nonzero(depth >= 2.0 * ds.attrs["dx_m"] - 1e-9)[0]
    spacing = float(ds["distance"][1] - ds["distance"][0])
    toe = float(ds["distance"][thick[-1]]) + 0.5 * spacing
    if abs(toe - summary["deposit_toe_m"]) > 1e-9:
        fail(f"deposit toe from the data {toe} != summary deposit_toe_m {summary['deposit_toe_m']}")
    if not np.all(np.isfinite(x)) or np.abs(np.hypot(u, w)).max() > 1e3:
        fail("non-finite or absurd fluid state in the last frame")
    print(f"check_output: OK: {nc}: {ds.sizes['time']} frames, {int(fluid.sum())} fluid particles, "
          f"front {front:.4f} m and deposit toe {toe:.4f} m equal the summary's")


def check_maps(ds, summary, nc):
    """A DEM run's maps: CF grid mapping, volume balance, and GDAL's georeferencing
    equal to the DEM's (the DEM named by the `dem` attribute, relative to cases/)."""
    import os
    import subprocess
    for name in ["max_flow_depth", "max_speed", "max_pressure", "arrival_time", "deposit_thickness", "bed_elevation"]:
        var = ds[name]
        if var.dims != ("northing", "easting") or var.attrs.get("grid_mapping") != "crs":
            fail(f"map {name} is on {var.dims} with grid_mapping {var.attrs.get('grid_mapping')!r}")
        if var.encoding.get("zlib") is not True:
            fail(f"map {name} is not deflate compressed: {var.encoding}")
    if "crs_wkt" not in ds["crs"].attrs or ds["easting"].attrs.get("standard_name") != "projection_x_coordinate":
        fail("the maps have no CF grid mapping (crs_wkt, projection_x_coordinate)")
    area = abs(float(ds["easting"][1] - ds["easting"][0]) * float(ds["northing"][1] - ds["northing"][0]))
    on_map = float(ds["flow_depth"].isel(time=-1).sum()) * area
    v = summary["volume"]
    if abs(on_map - v["on_map_m3"]) > 1e-6 * v["released_m3"]:
        fail(f"the last flow depth integrates to {on_map} m^3, the summary says {v['on_map_m3']}")
    if abs(v["relative_error"]) > 0.02:
        fail(f"volume balance off by {100 * v['relative_error']:.2f} %: {v}")
    m = summary["map"]
    for key, data in [("max_flow_depth_m", float(ds["max_flow_depth"].max())), ("deposit_volume_m3", on_map)]:
        if abs(m[key] - data) > 1e-9 * max(1.0, abs(data)):
            fail(f"the summary's map {key} {m[key]} != {data} from the maps")
    reached = float((ds["max_flow_depth"] >= m["depth_threshold_m"]).sum()) * area
    if abs(m["reached_area_m2"] - reached) > 1e-6:
        fail(f"the summary's reached area {m['reached_area_m2']} != {reached} m^2 from max_flow_depth")
    info = lambda path: json.loads(subprocess.run(["gdalinfo", "-json", path], capture_output=True, text=True, check=True).stdout)
    dem = info(os.path.join("cases", ds.attrs["dem"]))
    for name in ["max_flow_depth", "deposit_thickness", "arrival_time"]:
        got = info(f'NETCDF:"{nc}":{name}')
        if not np.allclose(got["geoTransform"], dem["geoTransform"], rtol=0, atol=1e-6) or got["size"] != dem["size"]:
            fail(f"gdalinfo places {name} at {got['geoTransform']} ({got['size']}), the DEM at {dem['geoTransform']} ({dem['size']})")
        srs = lambda i: i["coordinateSystem"]["wkt"]
        if "ID[\"EPSG\"" in srs(dem) and srs(dem).split("ID[")[-1] != srs(got).split("ID[")[-1]:
            fail(f"gdalinfo gives {name} another CRS than the DEM's")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
