//! The pressure solve stops at the compression target (`solver.compression`): it must
//! save iterations without moving the flow. Measured on the Martin & Moyce dam break
//! to t = 0.15 s (the surge along the floor): the default target against a solve to
//! rtol 1e-8 alone.
mod common;

use runout::scene::Scene;
use runout::simulation::Simulation;

fn run(sets: &[&str]) -> (Simulation<2>, u64) {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let (scene, _) = Scene::from_file_with(&common::case("dam_break.toml"), &sets).expect("case parses");
    let mut sim = Simulation::<2>::new(scene).unwrap();
    common::run_to(&mut sim, 0.15);
    let its = sim.ppe_iterations_total;
    (sim, its)
}

#[test]
fn compression_target_saves_iterations_without_moving_the_flow() {
    let _petsc = common::init();
    let (tight, its_tight) = run(&["solver.compression=0"]);
    let (target, its_target) = run(&[]);
    let (a, b) = (&tight.particles, &target.particles);
    let dx = a.spacing;
    let moved = (0..a.n_fluid).map(|i| (a.x[i] - b.x[i]).norm()).fold(0.0, f64::max);
    let moved_rms = ((0..a.n_fluid).map(|i| (a.x[i] - b.x[i]).norm_squared()).sum::<f64>() / a.n_fluid as f64).sqrt();
    println!(
        "dam break to 0.15 s: {} / {} steps, PPE iterations {its_tight} (rtol 1e-8) against {its_target} (compression target); positions differ by {:.2e} dx rms, {:.2e} dx at most",
        tight.step,
        target.step,
        moved_rms / dx,
        moved / dx
    );
    // Measured: 340 against 820 (2.2 against 5.3 a step).
    assert!((its_target as f64) < 0.5 * its_tight as f64, "{its_target} iterations against {its_tight}");
    // Measured: 4.9e-3 dx rms, 6.6e-2 dx at most. A splash particle may take another
    // path; the bulk may not.
    assert!(moved_rms < 0.02 * dx, "rms displacement {moved_rms}");
}
