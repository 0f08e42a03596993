//! 3D from the same source as 2D: a hydrostatic tank, the dam break in a periodic
//! channel against the 2D run, and the 3D output (x, y, z, u, v, w) with a restart.
mod common;

use runout::simulation::Simulation;
use std::path::PathBuf;
use std::process::Command;

#[test]
fn hydrostatic_pressure_and_rest_in_3d() {
    let _petsc = common::init();
    let scene = common::load("hydrostatic_3d.toml");
    assert_eq!(scene.dim, 3);
    let dx = scene.resolution.dx;
    let rho0 = scene.fluid.density;
    let g = -scene.gravity[2];
    let block = scene.fluid_blocks[0];
    let surface = block.max[2];
    let height = block.max[2] - block.min[2];
    let end = scene.time.end;
    let mut sim = Simulation::<3>::new(scene).unwrap();
    let mut its = Vec::new();
    while sim.time < end - 1e-12 {
        its.push(sim.advance(end).unwrap().ppe_iterations);
    }
    let p = &sim.particles;
    let (mut num, mut den, mut deep) = (0.0, 0.0, 0);
    for i in 0..p.n_fluid {
        let depth = surface - p.x[i][2];
        if depth > 2.0 * dx {
            let exact = rho0 * g * depth;
            num += (p.pressure[i] - exact).powi(2);
            den += exact * exact;
            deep += 1;
        }
    }
    let l2 = (num / den).sqrt();
    let u_ref = (g * height).sqrt();
    let u_max = sim.u_max();
    let it_mean = its.iter().sum::<u32>() as f64 / its.len() as f64;
    println!(
        "hydrostatic 3D: {} fluid, {} wall particles, {} steps, L2 pressure error {:.2} % over {deep} particles, max|u| = {:.2e} sqrt(gH), PPE its mean {:.2}",
        p.n_fluid,
        p.n_wall(),
        sim.step,
        100.0 * l2,
        u_max / u_ref,
        it_mean
    );
    common::record("Hydrostatic tank, 3D", "L2 pressure error at 1.5 s, dx = 2 cm", format!("{:.2} %", 100.0 * l2), "rho g depth", "< 1 %");
    assert!(l2 < 0.01, "L2 pressure error {l2}");
    assert!(u_max < 1e-3 * u_ref, "max |u| = {u_max} m/s vs sqrt(gH) = {u_ref}");
    for i in 0..p.n_fluid {
        let x = p.x[i];
        assert!((0..2).all(|a| x[a] > block.min[a] && x[a] < block.max[a]) && x[2] > 0.0, "fluid particle {i} left the tank: {x}");
    }
}

/// The same tank at h = 1.3 dx (about 75 neighbours instead of 270) to 3 s. With each
/// Robin row's depth read from its own kernel sum, its top row grew a mode from 1 s on
/// (alternate particles sinking 0.17 dx, 2.8e-3 sqrt(gH) at 3.1 s); with the depth its
/// nearest surface neighbours give, it rests.
#[test]
fn a_narrow_kernel_tank_rests_too() {
    let _petsc = common::init();
    let mut scene = common::load("hydrostatic_3d.toml");
    scene.resolution.h_factor = 1.3;
    let (dx, rho0, g) = (scene.resolution.dx, scene.fluid.density, -scene.gravity[2]);
    let surface = scene.fluid_blocks[0].max[2];
    let u_ref = (g * surface).sqrt();
    let end = 3.0;
    let mut sim = Simulation::<3>::new(scene).unwrap();
    let mut late = 0.0f64;
    while sim.time < end - 1e-12 {
        sim.advance(end).unwrap();
        if sim.time > 1.0 {
            late = late.max(sim.u_max());
        }
    }
    let p = &sim.particles;
    let (num, den) = (0..p.n_fluid).filter(|&i| surface - p.x[i][2] > 2.0 * dx).fold((0.0, 0.0), |(n, d), i| {
        let exact = rho0 * g * (surface - p.x[i][2]);
        (n + (p.pressure[i] - exact).powi(2), d + exact * exact)
    });
    let l2 = (num / den).sqrt();
    println!(
        "hydrostatic 3D at h = 1.3 dx: largest |u| over 1-3 s {:.2e} sqrt(gH), L2 pressure error {:.2} % at 3 s",
        late / u_ref,
        100.0 * l2
    );
    assert!(late < 1e-3 * u_ref, "largest |u| over 1-3 s = {late} m/s vs sqrt(gH) = {u_ref}");
    assert!(l2 < 0.01, "L2 pressure error {l2}");
}

/// Front x_front / a of a run at the times T = t sqrt(g / a) in `at`.
fn fronts<const D: usize>(mut sim: Simulation<D>, a: f64, at: &[f64]) -> Vec<f64> {
    let g = 9.81;
    at.iter()
        .map(|&t| {
            common::run_to(&mut sim, t * (a / g).sqrt());
            sim.front() / a
        })
        .collect()
}

#[test]
fn channel_dam_break_reproduces_the_2d_front() {
    let _petsc = common::init();
    let at = [1.0, 1.5, 2.0, 2.5, 3.0];
    let two = common::load("dam_break.toml");
    let three = common::load("dam_break_channel_3d.toml");
    assert_eq!((two.resolution.dx, three.resolution.dx), (0.005, 0.005), "the same resolution");
    let a = two.fluid_blocks[0].max[0];
    let z2 = fronts(Simulation::<2>::new(two).unwrap(), a, &at);
    let sim3 = Simulation::<3>::new(three).unwrap();
    let (nf3, nw3) = (sim3.particles.n_fluid, sim3.particles.n_wall());
    let z3 = fronts(sim3, a, &at);
    let rows: Vec<String> = at
        .iter()
        .zip(z2.iter().zip(&z3))
        .map(|(t, (p, q))| format!("T={t:.1} Z2={p:.3} Z3={q:.3} ({:+.2} %)", 100.0 * (q - p) / p))
        .collect();
    println!("channel dam break ({nf3} fluid, {nw3} wall particles in 3D):\n  {}", rows.join("\n  "));
    let worst = z2.iter().zip(&z3).map(|(p, q)| ((q - p) / p).abs()).fold(0.0, f64::max);
    common::record(
        "Dam break in a 3D channel",
        "front against the 2D run, 1 <= T <= 3, dx = a/20",
        format!("{:.2} %", 100.0 * worst),
        "the 2D run",
        "within 3 %",
    );
    for ((t, p), q) in at.iter().zip(&z2).zip(&z3) {
        assert!((q - p).abs() < 0.03 * p, "T = {t}: 3D front {q} vs 2D {p}");
    }
}

fn runout() -> Command {
    common::runout()
}

fn tmp(name: &str) -> PathBuf {
    common::tmp("3d", name)
}

#[test]
fn output_has_three_coordinates_and_restarts() {
    let case = common::case("dam_break_channel_3d.toml");
    let run = |end: f64, out: &PathBuf, restart: Option<&PathBuf>| {
        let mut c = runout();
        c.args(["run", case.to_str().unwrap(), "-q", "--set", &format!("time.end={end}"), "--out", out.to_str().unwrap()]);
        if let Some(r) = restart {
            c.args(["--restart", r.to_str().unwrap()]);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let full = tmp("full.nc");
    run(0.04, &full, None);
    let half = tmp("half.nc");
    run(0.02, &half, None);
    let rest = tmp("rest.nc");
    run(0.04, &rest, Some(&half));
    let f = netcdf::open(&full).unwrap();
    for v in ["x", "y", "z", "u", "v", "w", "pressure", "density"] {
        let var = f.variable(v).unwrap_or_else(|| panic!("no variable {v}"));
        assert_eq!(var.dimensions().iter().map(|d| d.name()).collect::<Vec<_>>(), ["time", "particle"], "{v}");
    }
    let frames = f.variable("time").unwrap().len();
    let y: Vec<f64> = f.variable("y").unwrap().get_values::<f64, _>((frames - 1, ..)).unwrap();
    assert!(y.iter().all(|&y| (0.0..0.04).contains(&y)), "y stays in the period");
    let r = netcdf::open(&rest).unwrap();
    for v in ["x", "y", "z"] {
        let a: Vec<f64> = f.variable(v).unwrap().get_values::<f64, _>((frames - 1, ..)).unwrap();
        let b: Vec<f64> = r.variable(v).unwrap().get_values::<f64, _>((frames - 1, ..)).unwrap();
        let worst = a.iter().zip(&b).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        // As in 2D: the restart's neighbour list differs only at the support's edge.
        assert!(worst < 1e-6, "{v}: restart differs by {worst} m");
    }
}

/// SPHERIC test 2 (Kleefsman et al. 2005): the water heights of the 3D dam break against
/// a box, at the coarse resolution CI affords (dx = 0.055 m, 3,960 fluid particles),
/// over the collapse and the first run-up (0..0.6 s). The depth at a probe is the fluid
/// volume over it per unit area (particle volumes spread with a 2 dx tent along x and y,
/// as bench/spheric2.py takes it). Measured here: rms 0.0064 m at H4 (in the column) and
/// 0.028 m at H3 (the front's first probe) against the experiment; the finer runs of
/// bench/spheric2.py are in docs/VALIDATION.md.
#[test]
fn spheric_test2_water_heights_in_the_collapse() {
    let _petsc = common::init();
    let scene = common::load("spheric_test2.toml");
    let (dx, ly) = (scene.resolution.dx, scene.boxes[0].max[1]);
    let text = std::fs::read_to_string(common::reference("spheric_test2_heights.csv")).unwrap();
    let rows: Vec<Vec<f64>> =
        text.lines().filter(|l| !l.starts_with('#')).skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    let measured = |t: f64, col: usize| -> f64 {
        let k = rows.partition_point(|r| r[0] < t).clamp(1, rows.len() - 1);
        let (a, b) = (&rows[k - 1], &rows[k]);
        a[col] + (b[col] - a[col]) * (t - a[0]) / (b[0] - a[0])
    };
    let mut sim = Simulation::<3>::new(scene).unwrap();
    let depth = |sim: &Simulation<3>, px: f64| -> f64 {
        let p = &sim.particles;
        let s = 2.0 * dx;
        (0..p.n_fluid)
            .map(|i| {
                let x = p.x[i];
                (1.0 - (x[0] - px).abs() / s).max(0.0) * (1.0 - (x[1] - 0.5 * ly).abs() / s).max(0.0) / (s * s) * dx.powi(3)
            })
            .sum()
    };
    let (mut e3, mut e4, mut n) = (0.0, 0.0, 0.0);
    for k in 1..=60 {
        let t = k as f64 * 0.01;
        common::run_to(&mut sim, t);
        let (h3, h4) = (depth(&sim, 1.456), depth(&sim, 2.606));
        e3 += (h3 - measured(t, 3)).powi(2);
        e4 += (h4 - measured(t, 4)).powi(2);
        n += 1.0;
    }
    let (rms3, rms4) = ((e3 / n).sqrt(), (e4 / n).sqrt());
    println!("SPHERIC test 2 at dx = {dx} m, 0..0.6 s: rms H3 {rms3:.4} m, H4 {rms4:.4} m");
    common::record(
        "SPHERIC test 2, 3D",
        "rms water height H4 / H3 over 0-0.6 s, dx = 0.055 m",
        format!("{rms4:.4} / {rms3:.4} m"),
        "Kleefsman et al. (2005)",
        "< 0.01 / 0.04 m",
    );
    assert!(rms4 < 0.01, "H4 (in the column): rms {rms4} m against the experiment");
    assert!(rms3 < 0.04, "H3 (the front's first probe): rms {rms3} m against the experiment");
}

/// A Bingham layer on a 30-degree slope (periodic along the slope, and across it in
/// 3D): the exact yield criterion and steady plug speed. The basal stress is
/// rho g sin(theta) h; below tau_y the layer must rest, above it the top
/// h_p = tau_y / (rho g sin(theta)) moves as a plug at u_p = rho g sin(theta) d^2 / (2 eta)
/// over a sheared layer d = h - h_p. Returns the plug's mean speed (particles in the top
/// 40 % of the layer, above the yield surface) and the largest speed at `end`.
fn slope(dim: usize, dx: f64, tau_y: f64, end: f64) -> (f64, f64) {
    let (gravity, periodic, lo, hi, top) = if dim == 3 {
        ("[4.905, 0.0, -8.4957]", "x = [0.0, 0.2]\ny = [0.0, 0.08]", "[0.0, 0.0, 0.0]", ("[0.2, 0.08, 0.1]", "[0.2, 0.08, 0.3]"), 2)
    } else {
        ("[4.905, -8.4957]", "x = [0.0, 0.2]", "[0.0, 0.0]", ("[0.2, 0.1]", "[0.2, 0.3]"), 1)
    };
    let text = format!(
        "name = \"bingham_slope_{dim}d\"\ndim = {dim}\ngravity = {gravity}\n[fluid]\ndensity = 1000.0\n[fluid.rheology]\nmodel = \"bingham\"\nviscosity = 10.0\nyield_stress = {tau_y}\neta_max = 1.0e8\n\
         [resolution]\ndx = {dx}\nh_factor = 2.0\n[time]\nend = {end}\ncfl = 0.1\ndt_max = 0.002\n[output]\ninterval = 0.1\n[periodic]\n{periodic}\n\
         [[fluid_block]]\nmin = {lo}\nmax = {}\n[[box]]\nmin = {lo}\nmax = {}\nsides = [\"bottom\"]\n",
        hi.0, hi.1
    );
    let scene = runout::scene::Scene::from_str(&text, "bingham_slope").unwrap();
    let plug_of = |x: &[f64], v: &[f64]| -> (f64, usize) {
        let top: Vec<usize> = (0..x.len()).filter(|&i| x[i] > 0.06).collect();
        (top.iter().map(|&i| v[i]).sum::<f64>() / top.len() as f64, top.len())
    };
    if dim == 3 {
        let mut sim = Simulation::<3>::new(scene).unwrap();
        common::run_to(&mut sim, end);
        let p = &sim.particles;
        let (z, u): (Vec<f64>, Vec<f64>) = (0..p.n_fluid).map(|i| (p.x[i][top], p.v[i][0])).unzip();
        (plug_of(&z, &u).0, sim.u_max())
    } else {
        let mut sim = Simulation::<2>::new(scene).unwrap();
        common::run_to(&mut sim, end);
        let p = &sim.particles;
        let (z, u): (Vec<f64>, Vec<f64>) = (0..p.n_fluid).map(|i| (p.x[i][top], p.v[i][0])).unzip();
        (plug_of(&z, &u).0, sim.u_max())
    }
}

/// The 3D layer against the exact solution and against the 2D section at the same dx.
/// At dx = 1 cm the sheared layer is 5 dx thick and the h = 2 dx kernel smooths the
/// shear rate across the yield surface, thinning it: the plug runs 48 % slow in 3D and
/// 47 % in 2D (measured at t = 1.5 s; 2D at t = 3 s: -47 % at dx = 1 cm, -15 % at 5 mm,
/// -2.5 % at 2.5 mm, docs/VALIDATION.md). So the 3D run is held to the 2D one at its dx,
/// and the 2D to a refinement that halves the error at least.
#[test]
fn a_bingham_layer_in_3d_rests_below_its_yield_and_flows_as_in_2d_above() {
    let _petsc = common::init();
    let (rho, g_sin, h, eta) = (1000.0, 4.905, 0.1, 10.0);
    let drive = rho * g_sin * h;
    let (rest_plug, rest_max) = slope(3, 0.01, drive / 0.8, 1.0);
    let tau_y = drive / 2.0;
    let d = h - tau_y / (rho * g_sin);
    let exact = rho * g_sin * d * d / (2.0 * eta);
    let (plug_3d, _) = slope(3, 0.01, tau_y, 1.5);
    let (plug_2d, _) = slope(2, 0.01, tau_y, 1.5);
    let (plug_fine, _) = slope(2, 0.005, tau_y, 1.5);
    let err = |u: f64| (u - exact) / exact;
    println!(
        "bingham slope: basal stress 0.8 tau_y in 3D: plug {rest_plug:.2e}, max |u| {rest_max:.2e} m/s; 2 tau_y at t = 1.5 s: exact plug {exact:.4} m/s, 3D dx = 1 cm {plug_3d:.4} ({:+.1} %), 2D dx = 1 cm {plug_2d:.4} ({:+.1} %), 2D dx = 5 mm {plug_fine:.4} ({:+.1} %)",
        100.0 * err(plug_3d),
        100.0 * err(plug_2d),
        100.0 * err(plug_fine)
    );
    common::record(
        "Bingham layer on a slope, 3D",
        "3D plug speed against the 2D section, dx = 1 cm",
        format!("{:+.1} %", 100.0 * (plug_3d / plug_2d - 1.0)),
        "the 2D section",
        "within 3 %",
    );
    assert!(rest_max < 1e-3, "below the yield the 3D layer rests: max |u| = {rest_max} m/s");
    assert!((plug_3d - plug_2d).abs() < 0.03 * plug_2d, "3D plug {plug_3d} m/s against the 2D section's {plug_2d} m/s");
    assert!(err(plug_fine).abs() < 0.5 * err(plug_2d).abs(), "refining dx halves the plug's error at least: {plug_2d} -> {plug_fine}");
}
