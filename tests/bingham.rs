//! Bingham plane Poiseuille flow: plug half-width tau_y / G within 1.5 dx, plug velocity
//! within 3 % of the exact steady value.
mod common;

use runout::rheology::Rheology;
use runout::simulation::Simulation;

#[test]
fn bingham_poiseuille_plug() {
    let _petsc = common::init();
    let scene = common::load("bingham_poiseuille.toml");
    let Some(Rheology::Bingham { viscosity: eta, yield_stress, .. }) = scene.fluid.rheology else { panic!("bingham case") };
    let tau_y = yield_stress.yield_stress.unwrap();
    let g = scene.fluid.density * scene.gravity[0];
    let l = scene.fluid_blocks[0].max[1] - scene.fluid_blocks[0].min[1];
    let dx = scene.resolution.dx;
    let half = tau_y / g;
    let u_plug = g * (0.5 * l - half).powi(2) / (2.0 * eta);
    let end = scene.time.end;
    let mut sim = Simulation::<2>::new(scene).unwrap();
    common::run_to(&mut sim, end);
    let p = &sim.particles;
    let (etas, _) = sim.rheology_fields().unwrap();
    // Unyielded: eta' far above eta (shear rate below tau_y / (99 eta)).
    let plug: Vec<usize> = (0..p.n_fluid).filter(|&i| etas[i] > 100.0 * eta).collect();
    let zs: Vec<f64> = plug.iter().map(|&i| p.x[i][1]).collect();
    let (zmin, zmax) = zs.iter().fold((f64::MAX, f64::MIN), |(a, b), &z| (a.min(z), b.max(z)));
    // Particle centres of the plug lie within it: the half-width is to the outer centres + dx/2.
    let measured_half = 0.5 * (zmax - zmin) + 0.5 * dx;
    let centre = (0..p.n_fluid).filter(|&i| (p.x[i][1] - 0.5 * l).abs() < 0.5 * dx + 1e-9).map(|i| p.v[i][0]).sum::<f64>()
        / (0..p.n_fluid).filter(|&i| (p.x[i][1] - 0.5 * l).abs() < 0.5 * dx + 1e-9).count().max(1) as f64;
    let plug_u = plug.iter().map(|&i| p.v[i][0]).sum::<f64>() / plug.len().max(1) as f64;
    println!(
        "bingham poiseuille: {} particles, {} steps, plug half-width {:.4} m (exact {half:.4}, {} plug particles), plug velocity {plug_u:.4} (centre {centre:.4}) vs exact {u_plug:.4} ({:+.2} %)",
        p.n_fluid,
        sim.step,
        measured_half,
        plug.len(),
        100.0 * (plug_u - u_plug) / u_plug
    );
    common::record(
        "Bingham Poiseuille",
        "plug velocity, L/40",
        format!("{:+.2} %", 100.0 * (plug_u / u_plug - 1.0)),
        "exact profile",
        "within 3 %",
    );
    assert!(!plug.is_empty(), "no unyielded plug");
    assert!((measured_half - half).abs() <= 1.5 * dx, "plug half-width {measured_half} vs {half}");
    assert!((plug_u - u_plug).abs() < 0.03 * u_plug, "plug velocity {plug_u} vs {u_plug}");
}

#[test]
fn bingham_couette_wall_shear_stress() {
    let _petsc = common::init();
    let scene = common::load("bingham_couette.toml");
    let Some(Rheology::Bingham { viscosity: eta, yield_stress, .. }) = scene.fluid.rheology else { panic!("bingham case") };
    let tau_y = yield_stress.yield_stress.unwrap();
    let gap = scene.fluid_blocks[0].max[1] - scene.fluid_blocks[0].min[1];
    let speed = scene.boxes[1].velocity[0];
    let dx = scene.resolution.dx;
    let exact = tau_y + eta * speed / gap;
    let end = scene.time.end;
    let mut sim = Simulation::<2>::new(scene).unwrap();
    common::run_to(&mut sim, end);
    let p = &sim.particles;
    let (etas, shear) = sim.rheology_fields().unwrap();
    let stress = |i: usize| etas[i] * shear[i];
    let wall_rows: Vec<usize> = (0..p.n_fluid).filter(|&i| p.x[i][1] < dx || p.x[i][1] > gap - dx).collect();
    let tau_wall = wall_rows.iter().map(|&i| stress(i)).sum::<f64>() / wall_rows.len() as f64;
    let tau_mean = (0..p.n_fluid).map(stress).sum::<f64>() / p.n_fluid as f64;
    // The velocity profile is linear: u = U z / H.
    let u_err = (0..p.n_fluid).map(|i| (p.v[i][0] - speed * p.x[i][1] / gap).abs()).fold(0.0, f64::max) / speed;
    println!(
        "bingham couette: {} particles, {} steps, wall shear stress {tau_wall:.4} Pa, mean {tau_mean:.4} Pa, exact {exact:.4} Pa ({:+.2} %), max velocity error {:.2} % of U",
        p.n_fluid,
        sim.step,
        100.0 * (tau_wall - exact) / exact,
        100.0 * u_err
    );
    common::record(
        "Bingham Couette",
        "wall shear stress",
        format!("{:+.2} %", 100.0 * (tau_wall / exact - 1.0)),
        "tau_y + eta U / H",
        "within 2 %",
    );
    assert!((tau_wall - exact).abs() < 0.02 * exact, "wall shear stress {tau_wall} vs {exact}");
    assert!((tau_mean - exact).abs() < 0.02 * exact, "mean shear stress {tau_mean} vs {exact}");
}

/// Largest fluid speed at t = 0.5 s and t = 1 s for a yield stress tau_y.
fn slope_speeds(tau_y: f64) -> (f64, f64, f64) {
    let mut scene = common::load("bingham_slope.toml");
    if let Some(Rheology::Bingham { yield_stress, .. }) = scene.fluid.rheology.as_mut() {
        yield_stress.yield_stress = Some(tau_y);
    }
    let g = scene.gravity;
    let h = scene.fluid_blocks[0].max[1];
    let drive = scene.fluid.density * g[0] * h;
    let mut sim = Simulation::<2>::new(scene).unwrap();
    common::run_to(&mut sim, 0.5);
    let half = sim.u_max();
    common::run_to(&mut sim, 1.0);
    (drive / tau_y, half, sim.u_max())
}

#[test]
fn bingham_layer_on_a_slope_rests_below_the_yield_and_flows_above() {
    let _petsc = common::init();
    let (ratio_rest, rest_half, rest_end) = slope_speeds(700.0);
    let (ratio_flow, flow_half, flow_end) = slope_speeds(100.0);
    println!(
        "bingham slope: rho g h sin(theta) / tau_y = {ratio_rest:.2}: max |u| {rest_half:.2e} -> {rest_end:.2e} m/s; ratio {ratio_flow:.2}: {flow_half:.3} -> {flow_end:.3} m/s"
    );
    assert!(ratio_rest < 1.0 && ratio_flow > 1.0);
    common::record(
        "Bingham layer on a 30 degree slope",
        "largest speed below the yield, after 2 s",
        format!("{rest_end:.1e} m/s"),
        "0 (rest)",
        "< 1e-3 m/s",
    );
    assert!(rest_end < 1e-3, "below the yield the layer rests: max |u| = {rest_end} m/s");
    assert!(rest_end <= 1.5 * rest_half + 1e-5, "no creep that grows in time: {rest_half} -> {rest_end}");
    assert!(flow_end > 100.0 * rest_end.max(1e-4), "above the yield the layer flows: {flow_end} m/s");
    assert!(flow_end > flow_half, "and accelerates towards its steady state: {flow_half} -> {flow_end}");
}
