"""Granular column collapse: run-out against the aspect ratio, for each yield-law
variant, at H0/dx = 20 and 40, against the published laws (data/reference/
granular_collapse_laws.csv). Writes a markdown table and a CSV into --work.

Planar (default): cases/granular_collapse.toml with the column's length, the box and dx
set for (a, H0/dx) by --set, run to rest. The run-out L_inf is the front of the
deposit's connected body (the largest x reached through gaps of at most 2h = 4 dx, so a
detached grain ahead does not count) plus dx/2; H_inf is the deposit's top at the wall.
--axisymmetric: cases/granular_collapse_3d.toml, a cylinder of radius R0 = H0 / a, and
the same measure along the radius.
Needs numpy and netCDF4 (the test venv has them):
.venv/bin/python bench/collapse.py [--aspects 0.5 1 2 3 4 6] [--resolutions 20 40] [--axisymmetric]
"""
import argparse
import csv
import json
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import netCDF4
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RUNOUT = ROOT / "target" / "release" / "runout"
H0 = 0.1  # the column's height in cases/granular_collapse.toml
TOE_DEPTH = 0.075  # the thick toe's depth over H0

# Yield-law variants: name -> --set overrides of the case (mu(I), overburden).
VARIANTS = {
    "mu(I), overburden": [],
    "mu(I), solved": ['fluid.rheology.yield_pressure="solved"'],
    "Coulomb mu_s, overburden": [
        'fluid.rheology={model="bingham", viscosity=0.05, cohesion=0.0, friction_deg=20.9, yield_pressure="overburden"}'
    ],
    "Coulomb mu_s, solved": ['fluid.rheology={model="bingham", viscosity=0.05, cohesion=0.0, friction_deg=20.9}'],
    # The floor as a basal Coulomb law at the material's own mu_s: the bed carries the
    # whole weight of every particle over it, however thin the layer.
    "mu(I), overburden, basal mu_s": ['basal={law="coulomb", mu=0.382}'],
    "Coulomb mu_s, overburden, basal mu_s": [
        'fluid.rheology={model="bingham", viscosity=0.05, cohesion=0.0, friction_deg=20.9, yield_pressure="overburden"}',
        'basal={law="coulomb", mu=0.382}',
    ],
}


def laws(geometry):
    """The published laws: rows (source, regime, a_min, a_max, prefactor, exponent)."""
    with open(ROOT / "data/reference/granular_collapse_laws.csv") as f:
        rows = [r for r in csv.DictReader(line for line in f if not line.startswith("#"))]
    return [r for r in rows if r["geometry"] == geometry]


def law_value(rows, source, a):
    """The law at a; between two regimes (the cross-over), the range the two span."""
    mine = [r for r in rows if r["source"] == source]
    for r in mine:
        if float(r["a_min"]) <= a <= float(r["a_max"]):
            return float(r["prefactor"]) * a ** float(r["exponent"])
    both = sorted(float(r["prefactor"]) * a ** float(r["exponent"]) for r in mine)
    return (both[0], both[-1])


def show(v):
    return f"{v[0]:.2f}-{v[1]:.2f}" if isinstance(v, tuple) else f"{v:.2f}"


def connected_front(x, dx):
    xs = np.sort(x)
    gaps = np.flatnonzero(np.diff(xs) > 4.0 * dx)
    return xs[gaps[0]] if len(gaps) else xs[-1]


def thick_toe(r, z, dx, depth):
    """The largest distance at which the deposit is at least `depth` thick: the largest
    r + dx/2 of the particles whose top (z + dx/2) is as high as depth."""
    thick = z + 0.5 * dx >= depth - 1e-12
    return float(np.max(r[thick])) + 0.5 * dx if thick.any() else 0.0


def run(variant, a, res, work, axisymmetric=False, reuse=False):
    dx = H0 / res
    l0 = H0 / a
    tag = "_".join(part.replace('(', '').replace(')', '').replace(' ', '_') for part in variant.split(', '))
    name = f"{'axi_' if axisymmetric else ''}{tag}_a{a}_r{res}"
    out = work / f"{name}.nc"
    if axisymmetric:
        # The floor reaches half as far again as the law's run-out from the axis.
        reach = l0 * (1.5 + 1.5 * (1.24 * a if a < 1.7 else 1.6 * a ** 0.5))
        scene, sets = "granular_collapse_3d.toml", [
            f'fluid_block=[{{min=[{-l0}, {-l0}, 0.0], max=[{l0}, {l0}, {H0}], shape="cylinder"}}]',
            f'box=[{{min=[{-reach}, {-reach}, 0.0], max=[{reach}, {reach}, {2 * H0}], sides=["bottom"]}}]',
        ]
    else:
        box = l0 * (2.0 + 2.5 * a) + 0.1
        scene, sets = "granular_collapse.toml", [
            f"fluid_block=[{{min=[0.0, 0.0], max=[{l0}, {H0}]}}]",
            f'box=[{{min=[0.0, 0.0], max=[{box}, {2 * H0}], sides=["left", "right", "bottom"]}}]',
        ]
    cmd = [str(RUNOUT), "run", str(ROOT / "cases" / scene), "--force", "--quiet", "--threads", "1",
           "--out", str(out), "--summary", str(work / f"{name}.json"), "--set", f"resolution.dx={dx}", "--set", "time.end=4.0"]
    for kv in sets + VARIANTS[variant]:
        cmd += ["--set", kv]
    t0 = time.time()
    if not (reuse and out.exists() and (work / f"{name}.json").exists()):
        subprocess.run(cmd, check=True)
    return dict(variant=variant, a=a, res=res, name=name, wall=time.time() - t0)


def measure(job, work, axisymmetric):
    """The run's deposit (read here, on one thread: HDF5 is not thread-safe)."""
    name, a, res = job["name"], job["a"], job["res"]
    dx, l0 = H0 / res, H0 / a
    with netCDF4.Dataset(work / f"{name}.nc") as f:
        fluid = f["kind"][:] == 0
        x, z = np.asarray(f["x"][-1, :][fluid]), np.asarray(f["z"][-1, :][fluid])
        r = np.hypot(x, np.asarray(f["y"][-1, :][fluid])) if axisymmetric else x
        t_end = float(f["time"][-1])
    with open(work / f"{name}.json") as f:
        at_rest = json.load(f)["stopped_at_s"] is not None
    l_inf = connected_front(r, dx) + 0.5 * dx
    # The front where the deposit is still 0.075 H0 thick (6 dx at H0/dx = 80, 1.5 at 20):
    # the thin tongue ahead of it resolves only as dx falls.
    toe = thick_toe(r, z, dx, TOE_DEPTH * H0)
    h_inf = float(np.max(z[r < 2 * dx])) + 0.5 * dx
    return dict(variant=job["variant"], a=a, res=res, dx=dx, runout=(l_inf - l0) / l0, toe=(toe - l0) / l0, height=h_inf / l0,
                at_rest=at_rest, t_end=t_end, wall=job["wall"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--aspects", type=float, nargs="+", default=[0.5, 1.0, 2.0, 3.0, 4.0, 6.0])
    ap.add_argument("--resolutions", type=int, nargs="+", default=[20, 40])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--axisymmetric", action="store_true", help="3D cylinders (cases/granular_collapse_3d.toml)")
    ap.add_argument("--reuse", action="store_true", help="measure the outputs already in --work instead of rerunning them")
    ap.add_argument("--work", default=str(ROOT / "target" / "collapse"))
    a = ap.parse_args()
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    jobs = [(v, asp, r) for v in a.variants for r in a.resolutions for asp in a.aspects]
    with ThreadPoolExecutor(a.jobs) as pool:
        done = list(pool.map(lambda j: run(*j, work, a.axisymmetric, a.reuse), jobs))
    results = [measure(j, work, a.axisymmetric) for j in done]
    rows = laws("axisymmetric" if a.axisymmetric else "planar")
    with open(work / "collapse.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(results[0]))
        w.writeheader()
        w.writerows(results)
    sources = sorted({r["source"] for r in rows})
    # The large-a regime whose exponent is fitted: above the laws' cross-over.
    large = 2.0 if a.axisymmetric else 3.0
    print("| variant | H0/dx | " + " | ".join(f"a = {x:g}" for x in a.aspects) + f" | exponent (a >= {large:g}) |")
    print("|---|---|" + "---|" * (len(a.aspects) + 1))
    for s in sources:
        print(f"| {s} | | " + " | ".join(show(law_value(rows, s, x)) for x in a.aspects) + " | |")
    for v in a.variants:
        for r in a.resolutions:
            got = {x["a"]: x for x in results if x["variant"] == v and x["res"] == r}
            big = [x for x in a.aspects if x >= large and got[x]["at_rest"]]
            slope = np.polyfit(np.log(big), np.log([got[x]["runout"] for x in big]), 1)[0] if len(big) >= 2 else float("nan")
            # A run that never came to rest has no run-out: it spread to the box's end.
            cell = lambda x: f"{got[x]['runout']:.2f}" if got[x]["at_rest"] else f"not at rest by {got[x]['t_end']:g} s"
            print(f"| {v} | {r} | " + " | ".join(cell(x) for x in a.aspects) + f" | {slope:.2f} |")
    print(f"\nthe front where the deposit is {TOE_DEPTH} H0 thick, (x_toe - L0) / L0:")
    for v in a.variants:
        for r in a.resolutions:
            got = {x["a"]: x for x in results if x["variant"] == v and x["res"] == r}
            print(f"| {v} | {r} | " + " | ".join(f"{got[x]['toe']:.2f}" for x in a.aspects) + " |")
    for v in a.variants:
        if len(a.resolutions) >= 2:
            r0, r1 = a.resolutions[:2]
            moves = [abs(next(x["runout"] for x in results if x["variant"] == v and x["res"] == r1 and x["a"] == asp)
                         / next(x["runout"] for x in results if x["variant"] == v and x["res"] == r0 and x["a"] == asp) - 1)
                     for asp in a.aspects]
            print(f"{v}: H0/dx {r0} -> {r1} moves the run-out by at most {100 * max(moves):.1f} %")
    print("wall seconds per run: " + ", ".join(f"{x['wall']:.0f}" for x in results))


if __name__ == "__main__":
    main()
