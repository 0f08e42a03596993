"""The dam break's bulk front at a/20, a/40 and a/80: its error against Martin & Moyce and
its convergence (each resolution against a/80), for 1 <= T <= 3.

The bulk front is the largest x of the fluid particles connected to the main body through
neighbours within 2h (h = 2 dx), so it ignores detached spray, unlike `runout study`'s
measure (the single leading particle). Needs numpy, scipy and netCDF4 (.venv-peers has
them): .venv-peers/bin/python bench/bulk_front.py [--set KEY=VALUE ...]
"""
import argparse
import math
import subprocess
from pathlib import Path

import netCDF4
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parent.parent
RUNOUT = ROOT / "target" / "release" / "runout"
A = 0.1  # the column's width in cases/dam_break.toml


def bulk_front(pts, dx):
    pairs = cKDTree(pts).query_pairs(4.0 * dx, output_type="ndarray")
    n = len(pts)
    _, label = connected_components(coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)), directed=False)
    return pts[label == np.bincount(label).argmax(), 0].max()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", action="append", default=[], help="scene overrides for every run")
    ap.add_argument("--work", default=str(ROOT / "target" / "bulk_front"))
    a = ap.parse_args()
    ref = np.loadtxt(ROOT / "data/reference/martin_moyce_1952_n1_front.csv", delimiter=",", skiprows=4)
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    fronts = {}
    for dx in (0.005, 0.0025, 0.00125):
        out = work / f"dx{dx}.nc"
        cmd = [RUNOUT, "run", ROOT / "cases/dam_break.toml", "--force", "--quiet", "--out", out,
               "--set", f"resolution.dx={dx}", "--set", "time.cfl=0.25", "--set", "output.interval=0.01"]
        for kv in a.set:
            cmd += ["--set", kv]
        subprocess.run(cmd, check=True)
        with netCDF4.Dataset(out) as f:
            t, fluid = f["time"][:], f["kind"][:] == 0
            T = t * math.sqrt(9.81 / A)
            frames = np.flatnonzero((T >= 1) & (T <= 3))
            z = np.array([bulk_front(np.column_stack([f["x"][k, :][fluid], f["z"][k, :][fluid]]), dx) / A for k in frames])
        fronts[dx] = (T[frames], z)
        z_ref = np.interp(T[frames], ref[:, 0], ref[:, 1])
        print(f"dx = {dx}: bulk front worst error against Martin & Moyce {100 * np.max(np.abs(z - z_ref) / z_ref):.1f} %", flush=True)
    T_fine, z_fine = fronts[0.00125]
    for dx in (0.005, 0.0025):
        z = np.interp(T_fine, *fronts[dx])
        print(f"dx = {dx} against a/80: worst {100 * np.max(np.abs(z - z_fine) / z_fine):.1f} %")


if __name__ == "__main__":
    main()
