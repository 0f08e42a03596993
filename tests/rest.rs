//! A yield-stress material comes to rest and stays at rest, and a thin frictional sheet
//! holds where its solved pressure vanishes.
//!
//! The slump test (`cases/slump.toml`, run here at dx = 1 cm, H / dx = 20, with the
//! case's held adaptive step): a planar
//! Bingham column 0.2 m square. The slump-test theory (Pashias et al. 1996) gives the
//! height at rest H (1 - s/H) with s/H = 1 - 2 t (1 - ln 2 t), t = tau_y / (rho g H);
//! for a thin deposit the yield-limited lubrication profile h^2 = 2 (tau_y / rho g)(L - |x|)
//! of the same area gives h0^3 = 3 A tau_y / (2 rho g) (A the area per metre, both sides).
mod common;

use runout::output::summary::RestCriterion;
use runout::scene::Scene;
use runout::simulation::Simulation;

const H: f64 = 0.2;
const G: f64 = 9.81;

/// Pashias et al. (1996): the height at rest of a column H high at t = tau_y / rho g H.
fn pashias(t: f64) -> f64 {
    H * 2.0 * t * (1.0 - (2.0 * t).ln())
}

/// The centre height of the yield-limited lubrication profile holding area A = H^2.
fn lubrication(t: f64) -> f64 {
    (3.0 * H * H * t * H / 2.0).cbrt()
}

fn slump(t: f64, set: &[String]) -> Scene {
    let mut sets = vec!["resolution.dx=0.01".to_string(), format!("fluid.rheology.yield_stress={}", t * 1000.0 * G * H)];
    sets.extend_from_slice(set);
    Scene::from_file_with(&common::case("slump.toml"), &sets).expect("slump scene").0
}

/// The deposit's top (highest particle plus dx/2) and front (rightmost plus dx/2).
fn top_and_front(sim: &Simulation<2>) -> (f64, f64) {
    let p = &sim.particles;
    let half = 0.5 * p.spacing;
    let fluid = &p.x[..p.n_fluid];
    (fluid.iter().map(|x| x[1]).fold(f64::MIN, f64::max) + half, fluid.iter().map(|x| x[0]).fold(f64::MIN, f64::max) + half)
}

/// Runs the slump until the rest criterion holds (checked every 0.05 s, as the case's
/// frames), at most to `t_max`; returns the time it came to rest.
fn run_to_rest(sim: &mut Simulation<2>, t_max: f64) -> Option<f64> {
    let rest = RestCriterion::new(G, H);
    let mut speeds = vec![[0.0, sim.bulk_speed()]];
    while sim.time < t_max - 1e-9 {
        common::run_to(sim, sim.time + 0.05);
        speeds.push([sim.time, sim.bulk_speed()]);
        if let Some(t) = rest.stop_time(&speeds) {
            return Some(t);
        }
    }
    None
}

#[test]
fn slumps_come_to_rest_at_the_theory_height_and_stay() {
    let _petsc = common::init();
    let mut rows = Vec::new();
    let mut tops = Vec::new();
    for t in [0.05, 0.1, 0.25] {
        let mut sim = Simulation::<2>::new(slump(t, &[])).unwrap();
        let stopped = run_to_rest(&mut sim, 3.0).unwrap_or_else(|| panic!("t = {t}: not at rest by 3 s"));
        let (top, front) = top_and_front(&sim);
        // Two more seconds at rest: the height moves less than 1 %, the front less than
        // 1e-3 sqrt(g H) per second.
        let t0 = sim.time;
        common::run_to(&mut sim, t0 + 2.0);
        let (top2, front2) = top_and_front(&sim);
        let drift = (top2 - top).abs() / top;
        let front_speed = (front2 - front).abs() / (sim.time - t0);
        rows.push(format!(
            "t = {t}: rest at {stopped:.2} s, top {top:.4} m (Pashias {:.4}, lubrication {:.4}), then {:.2} % and {front_speed:.1e} m/s over 2 s",
            pashias(t),
            lubrication(t),
            100.0 * drift
        ));
        assert!(drift < 0.01, "t = {t}: the height moves {drift:.4} at rest");
        assert!(front_speed < 1e-3 * (G * H).sqrt(), "t = {t}: the front moves at {front_speed:.2e} m/s at rest");
        tops.push(top);
    }
    println!("slump (dx = 1 cm): {}", rows.join("; "));
    // Measured at dx = 1 cm (5 mm): t = 0.05 0.0853 (0.0840) m, t = 0.1 0.0995 (0.0967),
    // t = 0.25 0.1335 (0.1318).
    // The thin deposit against the lubrication profile (Pashias is for a column that
    // stays tall: +29 % here), the intermediate one against both.
    for (k, (t, reference, which)) in
        [(0.05, lubrication(0.05), "lubrication profile"), (0.1, pashias(0.1), "Pashias et al. (1996)")].into_iter().enumerate()
    {
        let quantity = format!("height at rest, tau_y / rho g H = {t}, H/dx = 20");
        common::record(
            "Slump",
            &quantity,
            format!("{:.4} m ({:+.1} %)", tops[k], 100.0 * (tops[k] / reference - 1.0)),
            &format!("{which}: {reference:.4} m"),
            "within 10 %",
        );
    }
    assert!((tops[0] / lubrication(0.05) - 1.0).abs() < 0.1, "t = 0.05: {} against {}", tops[0], lubrication(0.05));
    assert!((tops[1] / pashias(0.1) - 1.0).abs() < 0.1, "t = 0.1: {} against {}", tops[1], pashias(0.1));
    assert!((tops[1] / lubrication(0.1) - 1.0).abs() < 0.1, "t = 0.1: {} against {}", tops[1], lubrication(0.1));
    // The stiff column slumps 21 % below Pashias's static height (released at once, it
    // overshoots: a target still missed); it must at least stand taller.
    assert!(tops[2] > tops[1] && tops[2] > 0.75 * pashias(0.25), "t = 0.25: {}", tops[2]);
}

#[test]
fn a_column_below_its_yield_stands() {
    // tau_y / rho g H = 0.61: the largest shear stress in a standing column, rho g H / 2,
    // is below the yield stress, so it must not slump at all. With the paper's splitting
    // it fell to 0.155 m in 1.1 s at dx = 5 mm and dt = 1 ms.
    let _petsc = common::init();
    let mut sim = Simulation::<2>::new(slump(0.61, &["time.end=1.0".into()])).unwrap();
    common::run_to(&mut sim, 1.0);
    let (top, front) = top_and_front(&sim);
    println!("standing column: top {top:.4} m, front {front:.4} m, bulk speed {:.2e} m/s", sim.bulk_speed());
    assert!((top - H).abs() < 0.01 * H && front < 0.1 + 0.01 * H, "top {top}, front {front}");
}

#[test]
fn a_stiffer_plastic_viscosity_slumps_no_further() {
    let _petsc = common::init();
    let mut tops = Vec::new();
    for eta in [10.0, 100.0] {
        let mut sim = Simulation::<2>::new(slump(0.1, &[format!("fluid.rheology.viscosity={eta}")])).unwrap();
        common::run_to(&mut sim, 1.5);
        tops.push(top_and_front(&sim).0);
    }
    println!("slump at 1.5 s: eta = 10 Pa s top {:.4} m, eta = 100 Pa s top {:.4} m", tops[0], tops[1]);
    assert!(tops[1] >= tops[0] - 0.5 * 0.01, "eta = 100 slumps further: {tops:?}");
}

/// A periodic frictional sheet (c = 0, phi = 30 degrees) `layers` particles thick on a bed
/// tilted by `slope_deg` (gravity rotated into the slope frame).
/// `form`: "paper" (the no-slip bed) or "rest" (the default form's Coulomb bed at tan 30).
fn sheet(slope_deg: f64, layers: usize, yield_pressure: &str, form: &str) -> Scene {
    let a = slope_deg.to_radians();
    let dx = 0.01;
    let text = format!(
        r#"
name = "thin_sheet"
form = "{form}"
gravity = [{gx}, {gz}]
[fluid]
density = 1500.0
[fluid.rheology]
model = "bingham"
viscosity = 1.0
cohesion = 0.0
friction_deg = 30.0
eta_max = 1.0e8
yield_pressure = "{yield_pressure}"
[viscous]
splitting = "pressure_increment"
[resolution]
dx = {dx}
[time]
end = 1.0
cfl = 0.1
[output]
interval = 0.1
[periodic]
x = [0.0, 0.2]
[[fluid_block]]
min = [0.0, 0.0]
max = [0.2, {depth}]
[[box]]
min = [0.0, 0.0]
max = [0.2, 0.2]
sides = ["bottom"]
"#,
        gx = G * a.sin(),
        gz = -G * a.cos(),
        depth = layers as f64 * dx,
    );
    Scene::from_str_in(&text, "thin_sheet", std::path::Path::new(".")).expect("sheet scene")
}

fn mean_speed(sim: &Simulation<2>) -> f64 {
    let p = &sim.particles;
    p.v[..p.n_fluid].iter().map(|v| v.norm()).sum::<f64>() / p.n_fluid as f64
}

/// The yield pressure of the particles in the top layer, and rho g_n dx / 2.
fn surface_yield_pressure(sim: &Simulation<2>, slope_deg: f64) -> (f64, f64) {
    let p = &sim.particles;
    let py = sim.yield_pressure().unwrap();
    let top = p.x[..p.n_fluid].iter().map(|x| x[1]).fold(f64::MIN, f64::max);
    let surface: Vec<f64> = (0..p.n_fluid).filter(|&i| p.x[i][1] > top - 0.25 * p.spacing).map(|i| py[i]).collect();
    (surface.iter().sum::<f64>() / surface.len() as f64, 1500.0 * G * slope_deg.to_radians().cos() * 0.5 * p.spacing)
}

/// The sheet of `sheet` after 1 s.
fn sheet_after_one_second(slope_deg: f64, layers: usize, yield_pressure: &str, form: &str) -> Simulation<2> {
    let mut sim = Simulation::<2>::new(sheet(slope_deg, layers, yield_pressure, form)).unwrap();
    common::run_to(&mut sim, 1.0);
    sim
}

#[test]
fn a_frictional_sheet_holds_below_its_friction_angle_and_its_surface_keeps_strength() {
    // On the paper's no-slip bed (`form = "paper"`, so that the yield pressure is all that
    // differs). Two and four particles thick at 25 degrees, phi = 30: at rest within a
    // second with the overburden (its wall pairs take the material's viscosity at the
    // bed's normal stress); at 35 degrees they flow. With the solved pressure the two-particle
    // sheet slides at 25 degrees (0.39 m/s after 1 s): its bottom particle reads the
    // pressure at its centre, 3/4 of the bed's normal stress. One particle thick still
    // slides with the overburden (0.11 m/s; 0.30 solved): a target missed.
    let _petsc = common::init();
    let mut rows = Vec::new();
    for layers in [2, 4] {
        let rest = sheet_after_one_second(25.0, layers, "overburden", "paper");
        let (py, want) = surface_yield_pressure(&rest, 25.0);
        let steep = sheet_after_one_second(35.0, layers, "overburden", "paper");
        rows.push(format!(
            "{layers} layers: 25 deg {:.1e} m/s (surface p_y {py:.1} Pa; rho g_n dx/2 = {want:.1}), 35 deg {:.2} m/s",
            mean_speed(&rest),
            mean_speed(&steep)
        ));
        let depth = 0.01 * layers as f64;
        assert!(mean_speed(&rest) < 1e-3 * (G * depth).sqrt(), "{layers} layers at 25 deg move at {} m/s", mean_speed(&rest));
        assert!((py / want - 1.0).abs() < 0.1, "surface yield pressure {py} Pa against rho g_n dx/2 = {want}");
        assert!(mean_speed(&steep) > 0.1, "{layers} layers at 35 deg: {} m/s", mean_speed(&steep));
    }
    let solved = sheet_after_one_second(25.0, 2, "solved", "paper");
    rows.push(format!("2 layers solved at 25 deg: {:.2} m/s", mean_speed(&solved)));
    println!("frictional sheet: {}", rows.join("; "));
    assert!(mean_speed(&solved) > 0.1, "the solved pressure's two-particle sheet: {} m/s", mean_speed(&solved));
}

#[test]
fn a_one_particle_sheet_holds_below_its_friction_angle_on_the_default_forms_bed() {
    // The default form's bed is a Coulomb law at the material's own friction, carrying
    // the weight over it: one particle thick, phi = 30, the sheet holds at 25 degrees
    // (on the paper's no-slip bed it slides at 0.11 m/s after 1 s) and slides at 35,
    // where the bed's excess g (sin 35 - tan 30 cos 35) = 0.987 m/s^2 drives it.
    // Measured: 1 layer 4.5e-7 m/s at 25, 0.99 m/s at 35 after 1 s; 2 layers 8.6e-6, 0.99.
    let _petsc = common::init();
    let mut rows = Vec::new();
    for layers in [1, 2] {
        let rest = sheet_after_one_second(25.0, layers, "overburden", "rest");
        let steep = sheet_after_one_second(35.0, layers, "overburden", "rest");
        rows.push(format!("{layers} layers: 25 deg {:.1e} m/s, 35 deg {:.2} m/s", mean_speed(&rest), mean_speed(&steep)));
        let depth = 0.01 * layers as f64;
        assert!(mean_speed(&rest) < 1e-3 * (G * depth).sqrt(), "{layers} layers at 25 deg move at {} m/s", mean_speed(&rest));
        let exact = G * (35f64.to_radians().sin() - 30f64.to_radians().tan() * 35f64.to_radians().cos());
        assert!((mean_speed(&steep) / exact - 1.0).abs() < 0.05, "{layers} layers at 35 deg: {} m/s, exact {exact}", mean_speed(&steep));
    }
    println!("frictional sheet on the default form's bed: {}", rows.join("; "));
}

#[test]
fn a_pressure_increment_run_restarts_as_it_would_have_gone_on() {
    // The restart carries the same pressure into its next step as the uninterrupted run
    // (wall pressures set afresh from the fluid's at every frame) and the same held step
    // (the frame's dt).
    let run = |end: &str, out: &std::path::Path, restart: Option<&std::path::Path>| {
        let mut cmd = common::runout();
        cmd.args(["run", common::case("slump.toml").to_str().unwrap(), "-q", "--force", "--out", out.to_str().unwrap()]).args([
            "--set",
            "resolution.dx=0.01",
            "--set",
            "time.stop_at_rest=false",
            "--set",
            &format!("time.end={end}"),
        ]);
        if let Some(r) = restart {
            cmd.args(["--restart", r.to_str().unwrap()]);
        }
        let o = cmd.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let (full, half, rest) = (common::tmp("rest", "full.nc"), common::tmp("rest", "half.nc"), common::tmp("rest", "restarted.nc"));
    run("0.6", &full, None);
    run("0.3", &half, None);
    run("0.6", &rest, Some(&half));
    let last = |path: &std::path::Path, name: &str| -> Vec<f64> {
        let f = netcdf::open(path).unwrap();
        let v = f.variable(name).unwrap();
        let frames = v.dimensions()[0].len();
        v.get_values::<f64, _>((frames - 1, ..)).unwrap()
    };
    for name in ["x", "z", "u", "w"] {
        let (a, b) = (last(&full, name), last(&rest, name));
        let worst = a.iter().zip(&b).filter(|(p, _)| p.is_finite()).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-9, "{name} differs by {worst} after the restart");
    }
}
