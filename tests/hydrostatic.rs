//! Hydrostatic tank: after settling, p = rho g depth within 1 % (L2, particles deeper
//! than 2 dx), the water at rest (max |u| < 1e-3 sqrt(g H)), dp/dz = rho g, and the
//! pressure's zero at the free surface.
mod common;

use runout::simulation::Simulation;

#[test]
fn hydrostatic_pressure_and_rest() {
    let _petsc = common::init();
    let scene = common::load("hydrostatic.toml");
    let dx = scene.resolution.dx;
    let rho0 = scene.fluid.density;
    let g = -scene.gravity[1];
    let block = scene.fluid_blocks[0];
    let (x0, x1) = (block.min[0], block.max[0]);
    let surface = block.max[1];
    let height = block.max[1] - block.min[1];
    let end = scene.time.end;
    let mut sim = Simulation::<2>::new(scene).unwrap();
    let mut its = Vec::new();
    while sim.time < end - 1e-12 {
        its.push(sim.advance(end).unwrap().ppe_iterations);
    }
    let p = &sim.particles;
    // Least-squares fit p = a + b z over particles deeper than 2 dx.
    let pts: Vec<(f64, f64)> = (0..p.n_fluid).filter(|&i| surface - p.x[i][1] > 2.0 * dx).map(|i| (p.x[i][1], p.pressure[i])).collect();
    let n = pts.len() as f64;
    let (sz, sp) = pts.iter().fold((0.0, 0.0), |(a, b), &(z, pr)| (a + z, b + pr));
    let (mz, mp) = (sz / n, sp / n);
    let (szz, szp) = pts.iter().fold((0.0, 0.0), |(a, b), &(z, pr)| (a + (z - mz).powi(2), b + (z - mz) * (pr - mp)));
    let slope = szp / szz;
    let intercept = mp - slope * mz;
    let zero_level = -intercept / slope;
    let (mut num, mut den) = (0.0, 0.0);
    for &(z, pr) in &pts {
        let exact = rho0 * g * (surface - z);
        num += (pr - exact).powi(2);
        den += exact * exact;
    }
    let l2 = (num / den).sqrt();
    let u_ref = (g * height).sqrt();
    let u_max = sim.u_max();
    let it_mean = its.iter().sum::<u32>() as f64 / its.len() as f64;
    println!(
        "hydrostatic: {} fluid particles, {} steps, L2 pressure error {:.2} % over {} particles, dp/dz = {:.2} (exact {:.2}), p = 0 at z = {:.4} m (surface {:.4} m, offset {:.2} dx), max|u| = {:.2e} sqrt(gH), PPE its mean {:.2}",
        p.n_fluid,
        sim.step,
        100.0 * l2,
        pts.len(),
        -slope,
        rho0 * g,
        zero_level,
        surface,
        (surface - zero_level) / dx,
        u_max / u_ref,
        it_mean
    );
    common::record("Hydrostatic tank, 2D", "L2 pressure error at 1.5 s, dx = 1 cm", format!("{:.2} %", 100.0 * l2), "rho g depth", "< 1 %");
    assert!(u_max < 1e-3 * u_ref, "max |u| = {u_max} m/s vs sqrt(gH) = {u_ref}");
    assert!((-slope / (rho0 * g) - 1.0).abs() < 0.01, "dp/dz = {} vs rho g = {}", -slope, rho0 * g);
    assert!((surface - zero_level).abs() < 0.25 * dx, "p = 0 level {zero_level} m vs surface {surface} m");
    assert!(l2 < 0.01, "L2 pressure error {l2}");
    for i in 0..p.n_fluid {
        assert!(p.x[i][0] > x0 && p.x[i][0] < x1 && p.x[i][1] > 0.0, "fluid particle {i} left the tank: ({}, {})", p.x[i][0], p.x[i][1]);
    }
}

/// Ending steps exactly at the frame times takes no extra steps: at rest dt = dt_max divides the
/// frame interval, and round-off in the summed time must not split a frame's last step
/// in two (the halved step's 1/dt^2 density term kicked the fluid at every frame:
/// 757 steps instead of 750 over this scene's 1.5 s).
#[test]
fn frames_are_reached_without_half_steps() {
    let _petsc = common::init();
    let scene = common::load("hydrostatic.toml");
    let (interval, dt_max) = (scene.output.interval, scene.time.dt_max.unwrap());
    let mut sim = Simulation::<2>::new(scene).unwrap();
    let mut dts = Vec::new();
    for frame in 1..=5 {
        let t = frame as f64 * interval;
        while sim.time < t - 1e-9 * interval {
            dts.push(sim.advance(t).unwrap().dt);
        }
    }
    let smallest = dts.iter().cloned().fold(f64::INFINITY, f64::min);
    println!("{} steps to t = {} s, smallest dt {smallest:e} s (dt_max {dt_max:e})", dts.len(), sim.time);
    assert_eq!(dts.len(), (5.0 * interval / dt_max).round() as usize, "one step per dt_max");
    assert!(smallest > dt_max * (1.0 - 1e-6), "a step of {smallest} s");
}
