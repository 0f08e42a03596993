//! Hard cases stay numerically stable. Each passes when, at every frame: no position or
//! velocity is NaN or infinite; no fluid particle is inside a wall or below the
//! terrain; every pressure solve converged (a step that does not converge is an error);
//! and the kinetic energy stays below the potential energy released so far plus 2 % of
//! the potential energy available (the fluid's, above the lowest wall particle): the
//! start-up, where the pressure builds from zero on a lattice, gives a little.
mod common;

use runout::scene::Scene;
use runout::simulation::Simulation;

/// Potential energy of the fluid relative to z = 0 (J per metre of depth).
fn potential(sim: &Simulation<2>) -> f64 {
    let p = &sim.particles;
    let g = -sim.scene.gravity[1];
    (0..p.n_fluid).filter(|&i| !sim.is_lost(i)).map(|i| p.mass * g * p.x[i][1]).sum()
}

/// Runs to `end` checking the criteria every `every` s; `inside_wall` says whether a
/// point lies inside solid. Returns (largest (KE - PE released) / PE available, largest
/// speed).
fn run_checked(sim: &mut Simulation<2>, end: f64, every: f64, inside_wall: &dyn Fn(f64, f64) -> bool) -> (f64, f64) {
    run_checked_steps(sim, end, u64::MAX, every, inside_wall)
}

/// `run_checked`, stopping also after `max_steps` steps.
fn run_checked_steps(sim: &mut Simulation<2>, end: f64, max_steps: u64, every: f64, inside_wall: &dyn Fn(f64, f64) -> bool) -> (f64, f64) {
    let pe0 = potential(sim);
    let p = &sim.particles;
    let floor = p.x[p.n_fluid..].iter().map(|x| x[1]).fold(f64::INFINITY, f64::min);
    let available = pe0 - p.n_fluid as f64 * p.mass * -sim.scene.gravity[1] * floor;
    let (mut worst_excess, mut vmax): (f64, f64) = (f64::NEG_INFINITY, 0.0);
    let mut t = 0.0;
    while t < end - 1e-12 && sim.step < max_steps {
        t = (t + every).min(end);
        while sim.time < t - 1e-12 && sim.step < max_steps {
            sim.advance(t).unwrap_or_else(|e| panic!("step failed at t = {}: {e}", sim.time));
        }
        let p = &sim.particles;
        for i in 0..p.n_fluid {
            assert!(
                p.x[i][0].is_finite() && p.x[i][1].is_finite() && p.v[i][0].is_finite() && p.v[i][1].is_finite(),
                "particle {i} not finite at t = {t}"
            );
            if !sim.is_lost(i) {
                assert!(!inside_wall(p.x[i][0], p.x[i][1]), "fluid particle {i} inside solid at ({}, {}), t = {t}", p.x[i][0], p.x[i][1]);
                vmax = vmax.max((p.v[i][0] * p.v[i][0] + p.v[i][1] * p.v[i][1]).sqrt());
            }
        }
        let released = pe0 - potential(sim);
        let ke = sim.kinetic_energy();
        worst_excess = worst_excess.max((ke - released) / available);
        assert!(ke <= released + 0.02 * available, "kinetic energy {ke} exceeds the potential energy released {released} by more than 2 % of the {available} available, at t = {t}");
    }
    (worst_excess, vmax)
}

#[test]
fn dam_break_overturning_on_the_far_wall() {
    // The surge hits the right wall at t ~ 0.3 s, climbs it and overturns; splash
    // particles fly off as single particles.
    let _petsc = common::init();
    let scene = common::load("dam_break.toml");
    let mut sim = Simulation::<2>::new(scene).unwrap();
    let (ratio, vmax) = run_checked(&mut sim, 0.8, 0.02, &|x, z| z < 0.0 || (!(0.0..=0.6).contains(&x) && z < 0.3));
    println!("overturning dam break to 0.8 s: KE - PE released <= {:.2} % of the PE available, max speed {vmax:.2} m/s", 100.0 * ratio);
}

#[test]
fn closed_tank_with_no_free_surface_stays_at_rest() {
    // A box full of water: no free surface, so the PPE is singular (pressure defined up
    // to a constant; the solver gets the constant null space).
    let _petsc = common::init();
    let text = "name = \"closed\"\n[fluid]\ndensity = 1000.0\nviscosity = 1.0\n[resolution]\ndx = 0.01\n[time]\nend = 0.5\ndt_max = 0.002\n\
        [[fluid_block]]\nmin = [0.0, 0.0]\nmax = [0.2, 0.2]\n[[box]]\nmin = [0.0, 0.0]\nmax = [0.2, 0.2]\nsides = [\"left\", \"right\", \"bottom\", \"top\"]\n";
    let mut sim = Simulation::<2>::new(Scene::from_str(text, "closed.toml").unwrap()).unwrap();
    let outside = |x: f64, z: f64| !(0.0..=0.2).contains(&x) || !(0.0..=0.2).contains(&z);
    let (_, vmax) = run_checked(&mut sim, 0.5, 0.05, &outside);
    let scale = (9.81f64 * 0.2).sqrt();
    println!("closed tank: max |u| = {:.2e} sqrt(gH) over 0.5 s", vmax / scale);
    assert!(vmax < 1e-2 * scale, "the full tank moves: {vmax} m/s");
}

#[test]
fn nearly_full_closed_tank_tipped_against_its_lid() {
    // A closed box with one row of air left under the lid and gravity tilted 17 degrees:
    // the fluid tips, its surface (22 to 45 particles of 380) slides along the lid into
    // the upper corner, where surface, lid and side wall meet. (A tank that fills to no
    // surface at all needs an inflow, which runout does not have.)
    let _petsc = common::init();
    let text = "name = \"filling\"\ngravity = [3.0, -9.81]\n[fluid]\ndensity = 1000.0\nviscosity = 1.0\n[resolution]\ndx = 0.01\n[time]\nend = 0.5\ndt_max = 0.002\n\
        [[fluid_block]]\nmin = [0.0, 0.0]\nmax = [0.2, 0.19]\n[[box]]\nmin = [0.0, 0.0]\nmax = [0.2, 0.2]\nsides = [\"left\", \"right\", \"bottom\", \"top\"]\n";
    let mut sim = Simulation::<2>::new(Scene::from_str(text, "filling.toml").unwrap()).unwrap();
    let outside = |x: f64, z: f64| !(0.0..=0.2).contains(&x) || !(0.0..=0.2).contains(&z);
    let (ratio, vmax) = run_checked(&mut sim, 0.5, 0.01, &outside);
    println!("filling tank: KE - PE released <= {:.2} % of the PE available, max speed {vmax:.3} m/s", 100.0 * ratio);
    assert!(vmax < 0.5, "the tipped fluid only settles: {vmax} m/s");
}

#[test]
fn release_over_a_near_vertical_cliff_and_a_sharp_corner() {
    // A plateau ending in an 88 degree cliff, a sharp foot, then a flat floor; the
    // release sits at the cliff edge and falls 0.8 m as a thin, fragmenting sheet.
    let _petsc = common::init();
    let text = "name = \"cliff\"\n[fluid]\ndensity = 1800.0\n[fluid.rheology]\nmodel = \"bingham\"\nviscosity = 5.0\nyield_stress = 20.0\n\
        [resolution]\ndx = 0.02\n[time]\nend = 1.5\n[terrain]\npoints = [[-0.1, 1.0], [0.5, 1.0], [0.528, 0.2], [0.6, 0.2], [3.0, 0.2]]\n\
        [[release]]\npolygon = [[0.0, 1.0], [0.5, 1.0], [0.5, 1.2], [0.0, 1.2]]\n[[box]]\nmin = [0.0, 0.0]\nmax = [3.0, 2.0]\nsides = [\"left\"]\n";
    let scene = Scene::from_str(text, "cliff.toml").unwrap();
    let profile = scene.profile.clone().unwrap();
    let mut sim = Simulation::<2>::new(scene).unwrap();
    let below = move |x: f64, z: f64| profile.elevation(x).is_some_and(|zt| z < zt - 0.01) || (x < 0.0 && z < 2.0);
    let (ratio, vmax) = run_checked(&mut sim, 1.5, 0.05, &below);
    println!(
        "cliff: KE - PE released <= {:.2} % of the PE available, max speed {vmax:.2} m/s (free fall over 0.8 m: {:.2})",
        100.0 * ratio,
        (2.0f64 * 9.81 * 0.8).sqrt()
    );
}

#[test]
fn coarse_and_narrow_kernels_stay_stable() {
    // h/dx from 1.2 to 2 and dx 10 times coarser than the validated dam break.
    let _petsc = common::init();
    let base = std::fs::read_to_string(common::case("dam_break.toml")).unwrap();
    for (dx, hf) in [(0.005, 1.2), (0.005, 1.5), (0.05, 2.0)] {
        let text = base
            .replace("dx = 0.005", &format!("dx = {dx}"))
            .replace("h_factor = 2.0", &format!("h_factor = {hf}"))
            .replace("max = [0.1, 0.1]", if dx > 0.01 { "max = [0.2, 0.2]" } else { "max = [0.1, 0.1]" });
        let mut sim = Simulation::<2>::new(Scene::from_str(&text, "variant.toml").unwrap()).unwrap();
        let n = sim.particles.n_fluid;
        let (ratio, vmax) = run_checked(&mut sim, 0.25, 0.05, &|x, z| z < 0.0 || (!(0.0..=0.6).contains(&x) && z < 0.3));
        println!(
            "dam break dx = {dx}, h/dx = {hf}: {n} fluid particles, KE - PE released <= {:.2} % of the PE available, max speed {vmax:.2}",
            100.0 * ratio
        );
    }
}

#[test]
fn density_from_air_to_rock_scales_out() {
    // The same dam break at rho = 1 and 20,000 kg/m^3 (the kinematic viscosity kept):
    // pressures scale with rho and the motion must not change.
    let _petsc = common::init();
    let base = std::fs::read_to_string(common::case("dam_break.toml")).unwrap();
    let mut fronts = Vec::new();
    for rho in [1.0, 1000.0, 20000.0] {
        let text = base
            .replace("density = 1000.0", &format!("density = {rho:.1}"))
            .replace("viscosity = 1.0e-3", &format!("viscosity = {:e}", 1e-6 * rho));
        let mut sim = Simulation::<2>::new(Scene::from_str(&text, "rho.toml").unwrap()).unwrap();
        let (ratio, _) = run_checked(&mut sim, 0.15, 0.05, &|x, z| z < 0.0 || (!(0.0..=0.6).contains(&x) && z < 0.3));
        println!("rho = {rho}: front {:.5} m at 0.15 s, KE - PE released <= {:.2} %", sim.front(), 100.0 * ratio);
        fronts.push(sim.front());
    }
    for f in &fronts {
        assert!((f - fronts[1]).abs() < 1e-6 * fronts[1], "fronts {fronts:?} depend on the density");
    }
}

/// The Wenjia gully run for 20,000 steps (t ~ 250 s: the flow stops at ~95 s, then the
/// deposit must stay put), with `[shifting]` as given. Long: over an hour each on one
/// core; `bash ci/long_cases.sh` runs both in parallel.
fn wenjia_for_20000_steps(shifting: bool) {
    let _petsc = common::init();
    let path = common::case("wenjia_gully.toml");
    let mut sets = vec!["time.stop_at_rest=false".to_string()];
    if shifting {
        sets.push("shifting.model=\"skillen\"".to_string());
    }
    let (scene, _) = Scene::from_file_with(&path, &sets).unwrap();
    assert_eq!(scene.shifting.is_some(), shifting);
    let profile = scene.profile.clone().unwrap();
    let dx = scene.resolution.dx;
    let mut sim = Simulation::<2>::new(scene).unwrap();
    let pe0 = potential(&sim);
    let below = move |x: f64, z: f64| profile.elevation(x).is_some_and(|zt| z < zt - 0.5 * dx);
    let started = std::time::Instant::now();
    let (ratio, vmax) = run_checked_steps(&mut sim, 600.0, 20_000, 5.0, &below);
    println!(
        "wenjia, shifting {}: {} steps to t = {:.1} s in {:.0} s, KE - PE released <= {:.2} % of the PE available, max speed {vmax:.1} m/s, {} particles lost, {} fluid",
        if shifting { "on" } else { "off" },
        sim.step,
        sim.time,
        started.elapsed().as_secs_f64(),
        100.0 * ratio,
        sim.lost_particles(),
        sim.particles.n_fluid
    );
    assert_eq!(sim.step, 20_000);
    // The deposit is at rest by the end, and stays there: the bulk kinetic energy (all
    // but the fastest 1 % of the particles) is below 1e-3 of the potential energy the
    // flow released.
    let (bulk, released) = (sim.kinetic_energy_bulk(), pe0 - potential(&sim));
    println!(
        "wenjia, shifting {}: bulk kinetic energy {bulk:.3e} J/m, potential energy released {released:.3e} J/m",
        if shifting { "on" } else { "off" }
    );
    assert!(
        bulk < 1e-3 * released,
        "the deposit still moves at step 20,000: bulk kinetic energy {bulk:.3e} J/m of {released:.3e} released"
    );
}

#[test]
#[ignore = "long: over an hour; run with ci/long_cases.sh"]
fn wenjia_20000_steps_with_shifting() {
    wenjia_for_20000_steps(true);
}

#[test]
#[ignore = "long: over an hour; run with ci/long_cases.sh"]
fn wenjia_20000_steps_without_shifting() {
    wenjia_for_20000_steps(false);
}
