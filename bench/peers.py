"""runout beside SPlisHSPlasH (DFSPH) and PySPH (IISPH) on a 2D dam break, and beside
SPlisHSPlasH on its 3D dam break (--dim 3).

Each code runs its own 2D dam-break scene at matched fluid particle counts and the same
simulated time on this machine's cores, and we report the wall time per simulated second
and the maximum density error of the last frame: max over fluid particles of
(rho - rho0) / rho0, each code's own summation density (runout's recomputed from the
final positions with its kernel, walls included, since its output holds the normalised
density). Scenes:

- SPlisHSPlasH: its DamBreakModel_2D.json (a 1.5 m square column in a 4 m tank), DFSPH,
  0.1 % density tolerance, with the particle radius set for the count (scene edits, not
  --param, which the 2D scene ignores for the radius);
- PySPH: `pysph run dam_break_2d --openmp --scheme iisph` (a 1 m x 2 m column), --dx
  set for the count (its IISPH diverged here at every spacing tried, see docs/PERFORMANCE.md);
- runout: the SPlisHSPlasH geometry with runout's defaults (`runout`), and with the
  defaults up to 9a9264e (`runout_before`: CFL 0.1, mixed-source relaxation 0.05, PPE
  to rtol 1e-8 with no compression target, BoomerAMG rebuilt every step with Falgout
  coarsening, classical interpolation and hybrid symmetric Gauss-Seidel sweeps), set
  through --set and PETSc options on the same binary, so one run compares them back to
  back. What no setting reverts: the matrix now goes to PETSc without a copy (13 ms a
  step at 20,000 unknowns before), so `runout_before` is that much faster than the old
  binary was.

In 3D (--dim 3, codes splishsplash and runout): SPlisHSPlasH's own DamBreakModel.json,
a 1 m cube column in a 4 x 3 x 1.5 m tank (3 m high), with the particle radius set for
the count, against runout's defaults on the same geometry (z up: the tank 4 x 1.5 m in
plan and 3 m high, its walls on every side but the top, the column 0.05 m off the end
wall and the floor as SPlisHSPlasH places it, centred across the tank).

Run it through bench/peers.sh, which installs the peers into .venv-peers.
"""
import argparse
import json
import math
import os
import platform
import re
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parent.parent
VENV = ROOT / ".venv-peers"
RUNOUT = ROOT / "target" / "release" / "runout"
GL = "/lib/x86_64-linux-gnu/libGLdispatch.so.0"


def errors(rho, rho0):
    """Largest and mean compression (rho - rho0) / rho0 over the fluid particles (0 where
    a particle is under-dense: surface particles lack neighbours)."""
    e = np.maximum(0.0, np.asarray(rho, float) / rho0 - 1.0)
    return {"density_error_max": float(e.max()), "density_error_mean": float(e.mean())}


def timed(cmd, cwd, env=None, log=None):
    t0 = time.perf_counter()
    with open(log, "w") if log else open(os.devnull, "w") as out:
        r = subprocess.run(cmd, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed (exit {r.returncode}); see {log}")
    return dt


# ---------------------------------------------------------------- SPlisHSPlasH
def read_vtk(path):
    """Points and the 'density' field of a SPlisHSPlasH legacy binary VTK file."""
    data = path.read_bytes()
    m = re.search(rb"POINTS (\d+) float\n", data)
    n = int(m.group(1))
    pts = np.frombuffer(data, ">f4", 3 * n, m.end()).reshape(n, 3)
    m = re.search(rb"density 1 (\d+) float\n", data)
    rho = np.frombuffer(data, ">f4", n, m.end()).astype(float)
    return pts, rho


def splash(n_target, t_end, work, dim=2):
    data = VENV / "bin" / "data"
    scene = json.loads((data / "Scenes" / ("DamBreakModel.json" if dim == 3 else "DamBreakModel_2D.json")).read_text())
    side = round(n_target ** (1.0 / 3.0)) if dim == 3 else round(math.sqrt(n_target))
    r = (1.0 if dim == 3 else 1.5) / side / 2.0
    c = scene["Configuration"]
    c.update({"pause": False, "particleRadius": r, "stopAt": t_end, "enableVTKExport": True,
              "enablePartioExport": False, "dataExportFPS": 1.0 / t_end, "particleAttributes": "velocity;density"})
    scene["RigidBodies"][0]["geometryFile"] = str(data / "models" / "UnitBox.obj")
    if dim == 2:
        scene["FluidBlocks"][0]["translation"] = [r, r, 0.0]
    work.mkdir(parents=True, exist_ok=True)
    path = work / "scene.json"
    path.write_text(json.dumps(scene, indent=1))
    env = dict(os.environ, LD_PRELOAD=GL)
    wall = timed([VENV / "bin" / "splash", "--no-gui", "--no-cache", "--output-dir", work / "out", path], work, env, work / "log.txt")
    frames = sorted((work / "out" / "vtk").glob("ParticleData_Fluid_*.vtk"), key=lambda p: int(p.stem.split("_")[-1]))
    _, rho = read_vtk(frames[-1])
    rho0 = scene["Materials"][0]["density0"]
    log = (work / "log.txt").read_text()
    step_s = float(re.search(r"Time sum: SimStep: ([0-9.eE+-]+) ms", log).group(1)) / 1e3
    return {"code": f"SPlisHSPlasH 2.19 DFSPH {dim}D", "fluid": len(rho), "sim_time_s": t_end, "wall_s": wall, "step_s": step_s,
            **errors(rho, rho0), "settings": "maxError 0.1 % (mean), CFL 1, dt <= 5 ms"}


# ---------------------------------------------------------------- PySPH
def pysph(n_target, t_end, work):
    dx = math.sqrt(2.0 / n_target)
    work.mkdir(parents=True, exist_ok=True)
    py = VENV / "bin" / "pysph"
    # PySPH 1.0b2's IISPH diverged here ("Domain size has increased by a large amount")
    # at every spacing tried, dx = 0.01 to 0.021, with and without --openmp: runs to
    # 0.02-0.1 s finish, runs to 0.5 s do not. The row then reports the failure.
    base = [py, "run", "dam_break_2d", "--openmp", "--scheme", "iisph", "--dx", f"{dx:.6f}"]
    # Compile the generated kernels first (PySPH caches them in ~/.pysph), untimed.
    timed(base + ["--tf", "0.0005", "-d", work / "warm", "--disable-output"], work, log=work / "warm.txt")
    wall = timed(base + ["--tf", str(t_end), "-d", work / "out", "--pfreq", "100000"], work, log=work / "log.txt")
    sys.path.insert(0, str(VENV / "lib"))
    from pysph.solver.utils import get_files, load
    last = get_files(str(work / "out"), "dam_break_2d")[-1]
    fluid = load(last)["arrays"]["fluid"]
    log = (work / "log.txt").read_text()
    took = re.search(r"Run took: ([0-9.]+) secs", log)
    return {"code": "PySPH 1.0b2 IISPH", "fluid": int(fluid.get_number_of_particles()), "sim_time_s": t_end, "wall_s": wall,
            "step_s": float(took.group(1)) if took else float("nan"), **errors(fluid.rho, 1000.0),
            "settings": "pysph defaults for dam_break_2d --scheme iisph"}


# ---------------------------------------------------------------- runout
def cubic(r, h, dim=2):
    q = r / h
    w = np.where(q < 1.0, 2.0 / 3.0 - q * q + 0.5 * q ** 3, np.where(q < 2.0, (2.0 - q) ** 3 / 6.0, 0.0))
    return (15.0 / (7.0 * math.pi * h * h) if dim == 2 else 3.0 / (2.0 * math.pi * h ** 3)) * w


# The defaults up to 9a9264e, as scene keys and PETSc options.
BEFORE_SETS = ["time.cfl=0.1", "pressure.relaxation=0.05", "solver.compression=0", "solver.rebuild_preconditioner_every=1"]
BEFORE_PETSC = ["-pc_hypre_boomeramg_relax_type_down", "symmetric-SOR/Jacobi", "-pc_hypre_boomeramg_relax_type_up", "symmetric-SOR/Jacobi",
                "-pc_hypre_boomeramg_coarsen_type", "Falgout", "-pc_hypre_boomeramg_interp_type", "classical",
                "-pc_hypre_boomeramg_agg_nl", "0", "-pc_hypre_boomeramg_P_max", "0"]


def peers_scene(n_target, t_end, dim):
    """runout's scene on SPlisHSPlasH's geometry at about n_target fluid particles: its
    name, TOML text and dx."""
    if dim == 3:
        dx = 1.0 / round(n_target ** (1.0 / 3.0))
        return "dam_break_peers_3d", f"""name = "dam_break_peers_3d"
description = "SPlisHSPlasH's DamBreakModel.json geometry: a 1 m cube column in a 4 x 1.5 x 3 m tank (z up)."
dim = 3
[fluid]
density = 1000.0
viscosity = 1.0e-3
[resolution]
dx = {dx!r}
[time]
end = {t_end}
[output]
interval = {t_end}
[[fluid_block]]
min = [0.05, 0.25, 0.05]
max = [1.05, 1.25, 1.05]
[[box]]
min = [0.0, 0.0, 0.0]
max = [4.0, 1.5, 3.0]
sides = ["left", "right", "bottom", "front", "back"]
""", dx
    dx = 1.5 / round(math.sqrt(n_target))
    return "dam_break_peers", f"""name = "dam_break_peers"
description = "SPlisHSPlasH's DamBreakModel_2D geometry: 1.5 m square column, 4 m tank."
[fluid]
density = 1000.0
viscosity = 1.0e-3
[resolution]
dx = {dx!r}
h_factor = 2.0
[time]
end = {t_end}
[output]
interval = {t_end}
[[fluid_block]]
min = [0.0, 0.0]
max = [1.5, 1.5]
[[box]]
min = [0.0, 0.0]
max = [4.0, 4.0]
sides = ["left", "right", "bottom"]
""", dx


def runout(n_target, t_end, work, sets=(), petsc=(), label="defaults", dim=2):
    """runout on SPlisHSPlasH's geometry (2D, or 3D with z up), with `sets` and `petsc`."""
    import netCDF4
    name, text, dx = peers_scene(n_target, t_end, dim)
    work.mkdir(parents=True, exist_ok=True)
    scene = work / f"{name}.toml"
    scene.write_text(text)
    out = work / "out.nc"
    cmd = [RUNOUT, "run", scene, "--force", "--quiet", "--out", out, "--summary", work / "summary.json"]
    for kv in sets:
        cmd += ["--set", kv]
    if petsc:
        cmd += ["--", *petsc]
    wall = timed(cmd, work, log=work / "log.txt")
    summary = json.loads((work / "summary.json").read_text())
    with netCDF4.Dataset(out) as f:
        pts = np.column_stack([f[v][-1, :].data for v in (("x", "y", "z") if dim == 3 else ("x", "z"))])
        kind = f["kind"][:].data
        h = float(f.getncattr("h_over_dx")) * dx
    rho0 = 1000.0
    k = np.arange(-5, 6) * dx
    mass = rho0 / cubic(np.sqrt(sum(g * g for g in np.meshgrid(*[k] * dim))), h, dim).sum()
    fluid = np.flatnonzero(kind == 0)
    tree = cKDTree(pts)
    pairs = tree.query_ball_point(pts[fluid], 2.0 * h)
    rho = np.array([mass * cubic(np.linalg.norm(pts[p] - pts[i], axis=1), h, dim).sum() for i, p in zip(fluid, pairs)])
    t = summary["timings"]
    step_s = sum(v for k, v in t.items() if k not in ("output", "forces"))
    petsc_names = f"{summary['petsc_options']['ksp_type']} + {summary['petsc_options']['pc_type']}"
    settings = f"{label}, " + (f"h/dx {h / dx:.2g}, " if dim == 3 else "")
    return {"code": f"runout {'3D ' if dim == 3 else ''}{petsc_names}", "fluid": int(len(fluid)), "wall": summary["particles"]["wall"],
            "sim_time_s": t_end, "wall_s": wall, "step_s": step_s, **errors(rho, rho0),
            "settings": f"{settings}{summary['steps']} steps, {summary['ppe']['iterations_mean']:.1f} PPE iterations per step",
            "ppe_iterations_mean": summary["ppe"]["iterations_mean"], "steps": summary["steps"],
            "stages_s": {k: v for k, v in t.items() if k != "forces"}}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="5000,20000")
    ap.add_argument("--time", type=float, default=0.5, help="simulated seconds")
    ap.add_argument("--codes", default="splishsplash,pysph,runout,runout_before")
    ap.add_argument("--work", default=str(ROOT / "target" / "peers"))
    ap.add_argument("--json", help="also write the rows here")
    ap.add_argument("--dim", type=int, default=2, choices=(2, 3), help="3: SPlisHSPlasH's 3D dam break (codes splishsplash, runout, runout_h13)")
    a = ap.parse_args()
    if a.dim == 3:
        # runout_h13: h = 1.3 dx (the default is the paper's 2 dx), on the same binary.
        runners = {"splishsplash": lambda n, t, w: splash(n, t, w, 3), "runout": lambda n, t, w: runout(n, t, w, dim=3),
                   "runout_h13": lambda n, t, w: runout(n, t, w, ["resolution.h_factor=1.3"], (), "h = 1.3 dx", 3)}
        if a.codes == ap.get_default("codes"):
            a.codes = "splishsplash,runout"
    else:
        runners = {"splishsplash": splash, "pysph": pysph, "runout": runout,
                   "runout_before": lambda n, t, w: runout(n, t, w, BEFORE_SETS, BEFORE_PETSC, "defaults up to 9a9264e")}
    rows = []
    for n in map(int, a.sizes.split(",")):
        for code in a.codes.split(","):
            work = Path(a.work) / f"{code}_{a.dim}d_{n}"
            shutil.rmtree(work, ignore_errors=True)
            print(f"peers: {code} at about {n} fluid particles, {a.time} s simulated", file=sys.stderr, flush=True)
            try:
                row = runners[code](n, a.time, work)
            except Exception as e:  # a peer that diverges is a result, not the end of the run
                last = [l for l in (work / "log.txt").read_text().splitlines() if "Error" in l or "WARNING" in l][-1:] if (work / "log.txt").exists() else []
                rows.append({"code": code, "target": n, "failed": f"{e}: {' '.join(last)}"})
                print(f"peers: {code} at {n} failed: {rows[-1]['failed']}", file=sys.stderr)
                continue
            row["wall_per_sim_s"] = row["wall_s"] / row["sim_time_s"]
            row["step_per_sim_s"] = row["step_s"] / row["sim_time_s"]
            rows.append(row)
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), platform.processor())
    print(f"machine: {os.cpu_count()} cores ({cpu}), {platform.platform()}")
    print("wall: the whole command; steps: the time-stepping loop alone (the code's own count); density error: last frame")
    print(f"{'code':<30} {'fluid':>6} {'sim s':>5} {'wall s':>7} {'wall/sim':>8} {'steps/sim':>9} {'err max':>8} {'err mean':>8}  settings")
    for r in rows:
        if "failed" in r:
            print(f"{r['code']:<30} {'~' + str(r['target']):>6}  failed: {r['failed'].split(';')[0]} ({r['failed'].split(': ')[-1][:80]})")
            continue
        print(f"{r['code']:<30} {r['fluid']:>6} {r['sim_time_s']:>5} {r['wall_s']:>7.1f} {r['wall_per_sim_s']:>8.1f} {r['step_per_sim_s']:>9.1f} "
              f"{100 * r['density_error_max']:>7.2f}% {100 * r['density_error_mean']:>7.3f}%  {r['settings']}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
