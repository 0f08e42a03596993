#!/usr/bin/env python3
"""Checks that the xarray recipe in docs/OUTPUT.md drops a frame cut short by a kill.

Usage: check_torn.py OUT.nc

Copies OUT.nc into a classic (live-format) file, writes the positions of one more frame
without its time (what a kill -9 mid-frame leaves), then runs the recipe's lines, taken
from docs/OUTPUT.md itself, and checks they keep exactly the original frames.
"""
import pathlib
import sys
import tempfile

import netCDF4
import numpy as np
import xarray as xr


def main(nc):
    doc = (pathlib.Path(__file__).parent.parent / "docs" / "OUTPUT.md").read_text()
    start = doc.index("# A run killed mid-frame can leave")
    recipe = doc[start:doc.index("\n", doc.index("ds = ds.isel(time=slice(0,", start))]
    with tempfile.TemporaryDirectory() as d:
        torn = f"{d}/torn.nc"
        with netCDF4.Dataset(nc) as src, netCDF4.Dataset(torn, "w", format="NETCDF3_64BIT_DATA") as dst:
            dst.setncatts({k: src.getncattr(k) for k in src.ncattrs()})
            for name, dim in src.dimensions.items():
                dst.createDimension(name, None if dim.isunlimited() else len(dim))
            for name, var in src.variables.items():
                vtype = "u1" if var.dtype == np.uint8 else var.dtype
                out = dst.createVariable(name, vtype, var.dimensions)
                out.setncatts({k: var.getncattr(k) for k in var.ncattrs()})
                out.set_auto_maskandscale(False)
                var.set_auto_maskandscale(False)
                out[...] = var[...]
            frames = len(src.dimensions["time"])
            dst.variables["x"][frames, :] = 0.5
        ds = xr.open_dataset(torn)
        if ds.sizes["time"] != frames + 1:
            sys.exit(f"check_torn: FAIL: the torn copy has {ds.sizes['time']} frames, expected {frames + 1}")
        scope = {"ds": ds, "np": np, "xr": xr}
        exec(recipe, scope)
        kept = scope["ds"].sizes["time"]
        if kept != frames:
            sys.exit(f"check_torn: FAIL: the recipe kept {kept} frames of {frames} complete ones")
        print(f"check_torn: the docs/OUTPUT.md recipe keeps the {frames} complete frames and drops the torn one")


if __name__ == "__main__":
    main(sys.argv[1])
