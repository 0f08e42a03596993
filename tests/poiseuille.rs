//! Newtonian plane Poiseuille start-up (Morris et al. 1997 series solution): the velocity
//! profile within 2 % of u_max at three times, and the error falls with resolution.
mod common;

use runout::reference::poiseuille_startup;
use runout::scene::{Scene, ViscousScheme};
use runout::simulation::Simulation;

/// Max and L2 errors (relative to the steady u_max) at each time.
fn errors(scene: Scene, times: &[f64]) -> Vec<(f64, f64)> {
    let f = scene.gravity[0];
    let nu = scene.fluid.viscosity / scene.fluid.density;
    let l = scene.fluid_blocks[0].max[1] - scene.fluid_blocks[0].min[1];
    let u_max = f * l * l / (8.0 * nu);
    let mut sim = Simulation::<2>::new(scene).unwrap();
    times
        .iter()
        .map(|&t| {
            common::run_to(&mut sim, t);
            let p = &sim.particles;
            let (mut emax, mut e2) = (0.0f64, 0.0);
            for i in 0..p.n_fluid {
                let e = (p.v[i][0] - poiseuille_startup(p.x[i][1], sim.time, f, nu, l)).abs() / u_max;
                emax = emax.max(e);
                e2 += e * e;
                assert!(p.v[i][1].abs() < 0.02 * u_max, "cross-flow w = {} at particle {i}", p.v[i][1]);
            }
            (emax, (e2 / p.n_fluid as f64).sqrt())
        })
        .collect()
}

#[test]
fn startup_profile_matches_the_series_solution() {
    let _petsc = common::init();
    let times = [0.05, 0.2, 1.0];
    for scheme in [ViscousScheme::Implicit, ViscousScheme::Explicit] {
        let mut scene = common::load("poiseuille.toml");
        scene.viscous.scheme = Some(scheme);
        let errs = errors(scene, &times);
        println!(
            "poiseuille {scheme:?} dx = L/40: {:?}",
            errs.iter().zip(times).map(|((m, l2), t)| format!("t={t}: max {:.2} % L2 {:.2} %", 100.0 * m, 100.0 * l2)).collect::<Vec<_>>()
        );
        let worst = errs.iter().map(|e| e.0).fold(0.0, f64::max);
        common::record(
            "Newtonian Poiseuille start-up",
            &format!("largest error over u_max, t = 0.05-1 s, L/40, {scheme:?}"),
            format!("{:.2} %", 100.0 * worst),
            "series solution",
            "< 2 %",
        );
        for ((emax, _), t) in errs.iter().zip(times) {
            assert!(*emax < 0.02, "{scheme:?}: max error {emax} of u_max at t = {t}");
        }
    }
}

#[test]
fn error_falls_with_resolution() {
    let _petsc = common::init();
    let mut rows = Vec::new();
    for n in [10.0, 20.0, 40.0] {
        let mut scene = common::load("poiseuille.toml");
        scene.resolution.dx = 1.0 / n;
        scene.periodic.as_mut().unwrap().x = Some([0.0, 10.0 / n]);
        scene.fluid_blocks[0].max[0] = 10.0 / n;
        scene.boxes[0].max[0] = 10.0 / n;
        let e = errors(scene, &[0.2])[0].1;
        rows.push((1.0 / n, e));
    }
    let orders: Vec<f64> = rows.windows(2).map(|w| (w[0].1 / w[1].1).ln() / (w[0].0 / w[1].0).ln()).collect();
    println!("poiseuille L2 error at t = 0.2 against dx: {rows:?}, observed orders {orders:?}");
    assert!(rows[1].1 < rows[0].1 && rows[2].1 < rows[1].1, "error falls with resolution: {rows:?}");
    assert!(orders.iter().all(|&o| o > 0.8), "observed order {orders:?}");
}
