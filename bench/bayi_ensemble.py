"""The field ensemble: members of the Bayi gully's 2D section
(cases/bayi_3d_section.toml) over the ranges of the seed paper's sensitivity study,
scored against the reconstructed event, at two resolutions (docs/VALIDATION.md).

The seed (its Table 3 and the text around it) varied the viscosity fivefold up and down
(eta = 112 Pa s: 22.4 to 560) and cohesion and friction twofold (c = 2 kPa: 1 to 4 kPa;
phi = 12 degrees: 6 to 24). Here each varies log-uniformly over its range (a factor is
as likely up as down), jointly, in a Latin hypercube of --samples members (AvaFrame's
default is 40), seed 2010.

What the ensemble is scored against. The seed shows the surveyed deposit only as a
figure (Fig. 7, not digitised here) and says the simulated run-out, coverage and
thickness match it closely, with the deposit at the gully mouth, where the real flow
buried the road and houses. The repository's scenes reconstruct that simulation (the
terrain from the seed's text, c and phi chosen so the deposit reaches the mouth); the
"reconstructed event" is therefore the deterministic run of the section at the scene's
own values. From it (`--footprints`) this script writes, on the map (EPSG:32648):
  - the impact area: the bins where its max flow depth exceeded 0.1 m;
  - the deposit: the stretch holding the central 90 % of its deposit (x_05 to x_95 of
    the deposit area along the thalweg, deposit thickness > 0.1 m),
each as a polygon along the thalweg as wide as the 3D reconstruction's floor (so the
3D ensemble can be scored against the same files). It is a self-consistent reference,
not a survey: the ROC says how sharply the parameter ranges' spread brackets the
reconstruction.

Usage (from the repository root, after `cargo build --release`):

    .venv/bin/python bench/bayi_ensemble.py --footprints --dx 4 --end 200   # the reference
    .venv/bin/python bench/bayi_ensemble.py --footprints --dx 8 --end 0 --refine 6 4 \
        --impact /tmp/i8.geojson --deposit /tmp/d8.geojson               # refinement
    .venv/bin/python bench/bayi_ensemble.py --dx 4 --end 200 --samples 40   # as tabulated (and 20)
    .venv/bin/python bench/bayi_ensemble.py --dx 8 --end 0 --samples 40 --out DIR8 \
        --impact F --deposit F                                           # the scene as shipped

--footprints writes the reference's footprints at --dx to --impact and --deposit
(by default cases/gullies/bayi_3d/reconstructed_{impact,deposit}.geojson, the shipped
files: dx = 4 m to 200 s); without it the ensemble is scored against those files. A finished ensemble is scored again, not rerun.
RUNOUT overrides the binary (copy it elsewhere to rebuild while members run).
"""
import argparse
import json
import os
import subprocess
import sys
import time

import netCDF4
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RUNOUT = os.environ.get("RUNOUT", os.path.join(ROOT, "target", "release", "runout"))
SCENE = os.path.join(ROOT, "cases", "bayi_3d_section.toml")
FOOTPRINTS = os.path.join(ROOT, "cases", "gullies", "bayi_3d")
IMPACT = os.path.join(FOOTPRINTS, "reconstructed_impact.geojson")
DEPOSIT = os.path.join(FOOTPRINTS, "reconstructed_deposit.geojson")
VARY = [
    "fluid.rheology.cohesion=loguniform(1000,4000)",
    "fluid.rheology.friction_deg=loguniform(6,24)",
    "fluid.rheology.viscosity=loguniform(22.4,560)",
]
# The section's distance d lies at easting E0 + d on the northing N0 (the thalweg runs
# due east: the scene's [georeference]); the 3D reconstruction's x is d + X0.
E0, N0, X0 = 338156.0, 3440000.0, 1156.0
MOUTH = 3107.0  # the gully mouth, along the section (x = 4,263 m in the reconstruction)
DEPTH, DEPOSIT_DEPTH = 0.1, 0.1


def floor_half_width(d):
    """Half the 3D reconstruction's floor (reconstruct_3d.floor_and_bank) plus a cell."""
    x = d + X0
    length = (2456.0 - 850.0) / 0.3767
    f = 0.0 if x <= length else min(1.0, (x - length) / 200.0)
    return 0.5 * (40.0 + f * 120.0) + 10.0


def polygons(stretches, what):
    feats = []
    for a, b in stretches:
        ds = list(np.arange(a, b, 10.0)) + [b]
        upper = [[E0 + d, N0 + floor_half_width(d)] for d in ds]
        lower = [[E0 + d, N0 - floor_half_width(d)] for d in reversed(ds)]
        ring = upper + lower + [upper[0]]
        feats.append({"type": "Feature", "properties": {"what": what, "from_m": round(a, 1), "to_m": round(b, 1)},
                      "geometry": {"type": "Polygon", "coordinates": [ring]}})
    return {"type": "FeatureCollection", "name": what,
            "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32648"}}, "features": feats}


def stretches_of(d, inside):
    half = 0.5 * (d[1] - d[0])
    out, start = [], None
    for k, i in enumerate(inside):
        if i and start is None:
            start = d[k] - half
        if not i and start is not None:
            out.append((start, d[k - 1] + half))
            start = None
    if start is not None:
        out.append((start, d[-1] + half))
    return out


def quantile_x(d, w, q):
    c = np.cumsum(w) / np.sum(w)
    return float(d[np.searchsorted(c, q)])


def settings(dx, end):
    return ["--set", f"resolution.dx={dx}"] + (["--set", f"time.end={end}"] if end else [])


def reference(dx, end, out):
    nc = os.path.join(out, f"reference_dx{dx:g}" + (f"_t{end:g}" if end else "") + ".nc")
    if not os.path.exists(nc):
        t = time.time()
        subprocess.run([RUNOUT, "run", SCENE, "--out", nc] + settings(dx, end), check=True, stdout=subprocess.DEVNULL)
        print(f"reference at dx = {dx:g} m: {time.time() - t:.0f} s", file=sys.stderr)
    f = netCDF4.Dataset(nc)
    d = f["distance"][:].filled(np.nan)
    reached = f["max_flow_depth"][:].filled(0.0) > DEPTH
    dep = f["deposit_thickness"][:].filled(0.0)
    w = np.where(dep > DEPOSIT_DEPTH, dep, 0.0) * (d[1] - d[0])
    q = {p: quantile_x(d, w, p) for p in (0.01, 0.05, 0.5, 0.95, 0.99)}
    impact = stretches_of(d, reached)
    return {"dx": dx, "impact": impact, "deposit": (q[0.05], q[0.95]), "quantiles": q, "deposit_area_m2": float(w.sum()),
            "largest_m": float(dep.max())}


def footprints(args):
    os.makedirs(args.out, exist_ok=True)
    refs = [reference(args.dx, args.end, args.out)] + [reference(dx, args.end, args.out) for dx in args.refine]
    print("| dx | impact (max flow depth > 0.1 m), m along the section | deposit x_01 / x_05 / x_50 / x_95 / x_99, m | deposit area, m^2 | largest thickness, m |")
    print("|---|---|---|---|---|")
    for r in refs:
        q = r["quantiles"]
        imp = ", ".join(f"{a:.0f}-{b:.0f}" for a, b in r["impact"])
        print(f"| {r['dx']:g} | {imp} | {q[0.01]:.0f} / {q[0.05]:.0f} / {q[0.5]:.0f} / {q[0.95]:.0f} / {q[0.99]:.0f} | {r['deposit_area_m2']:.0f} | {r['largest_m']:.1f} |")
    ref = refs[0]
    for path, what, stretches in [(args.impact, "reconstructed impact area", ref["impact"]), (args.deposit, "reconstructed deposit", [ref["deposit"]])]:
        with open(path, "w") as f:
            json.dump(polygons(stretches, what), f)
            f.write("\n")
        print(f"wrote {os.path.relpath(path, ROOT)}", file=sys.stderr)


def ensemble(args):
    folder = os.path.join(args.out, "ensemble")
    cmd = [RUNOUT, "ensemble", SCENE, "--out", folder, "--samples", str(args.samples), "--seed", "2010", "--jobs", str(args.jobs),
           "--observed", args.impact, "--observed-deposit", args.deposit] + settings(args.dx, args.end)
    for v in VARY:
        cmd += ["--vary", v]
    t = time.time()
    subprocess.run(cmd, check=True)
    print(f"ensemble: {time.time() - t:.0f} s wall (members already finished are not rerun)", file=sys.stderr)
    f = netCDF4.Dataset(os.path.join(folder, "ensemble.nc"))
    d = f["distance"][:]
    k = int(np.argmin(np.abs(d - MOUTH)))
    print(f"members finished {f.members_finished} of {f.members}, failed {f.members_failed}")
    print(f"AUROC impact {f.auroc:.3f} ({f.auroc_of}); deposit {f.deposit_auroc:.3f} ({f.deposit_auroc_of})")
    for field in ("max_flow_depth", "deposit_thickness", "max_pressure", "max_speed"):
        p, th = f[f"{field}_exceedance_probability"][:], f[f"threshold_{field}"][:]
        for j, t in enumerate(th):
            lengths = [float((p[j] >= lv).sum() * (d[1] - d[0])) for lv in (0.05, 0.5, 0.95)]
            print(f"P({field} > {t:g}) at the mouth ({d[k]:.0f} m): {p[j][k]:.3f}; length where P >= 0.05 / 0.5 / 0.95: "
                  + " / ".join(f"{x:.0f}" for x in lengths) + " m")
    # AUROC ranks; it does not say whether the levels are right. The hit and false-alarm
    # rates of the maps at P >= 0.05, 0.5 and 0.95 do.
    for fp, field in (("observed_footprint", "max_flow_depth"), ("observed_deposit", "deposit_thickness")):
        obs = f[fp][:] == 1
        p = f[f"{field}_exceedance_probability"][0]
        rates = [(float((p[obs] >= lv).mean()), float((p[~obs] >= lv).mean())) for lv in (0.05, 0.5, 0.95)]
        print(f"{fp} ({obs.sum()} of {obs.size} bins) against P({field}): true / false positive rate at P >= 0.05, 0.5, 0.95: "
              + ", ".join(f"{t:.2f} / {fa:.2f}" for t, fa in rates))
    for name in ("member_runout_m", "member_toe_travel_m"):
        if name in f.variables:
            v = f[name][:].compressed()
            print(f"{name}: min {v.min():.0f}, 5/50/95 % {np.percentile(v, 5):.0f} / {np.percentile(v, 50):.0f} / {np.percentile(v, 95):.0f}, max {v.max():.0f}")
    # Which key moves the run-out: Spearman's rank correlation over the finished members.
    ok = f["member_status"][:] == 0
    rank = lambda a: np.argsort(np.argsort(a))
    for key in [v for v in f.variables if v.startswith("member_fluid")]:
        x = f[key][:][ok]
        r = [np.corrcoef(rank(x), rank(f[n][:][ok]))[0, 1] for n in ("member_toe_travel_m", "member_runout_m")]
        print(f"{key}: Spearman rank correlation with the toe's travel {r[0]:+.2f}, with the front's run-out {r[1]:+.2f}")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--footprints", action="store_true", help="run the reference and write the reconstructed footprints")
    p.add_argument("--refine", type=float, nargs="*", default=[], help="also run the reference at these dx, to show how far its footprint moves")
    p.add_argument("--dx", type=float, default=4.0, help="the members' (and the reference's) particle spacing, m")
    p.add_argument("--end", type=float, default=200.0, help="the members' end time, s (0: the scene's, 600 s)")
    p.add_argument("--samples", type=int, default=40)
    p.add_argument("--impact", default=IMPACT, help="the impact area's polygon file (written by --footprints, read by the ensemble)")
    p.add_argument("--deposit", default=DEPOSIT, help="the deposit's polygon file")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default="bayi_ensemble")
    args = p.parse_args()
    if args.footprints:
        footprints(args)
    else:
        ensemble(args)


if __name__ == "__main__":
    main()
