//! Martin & Moyce (1952) square-column dam break against the reference data in data/reference/.
mod common;

use runout::scene::ReferenceKind;
use runout::simulation::Simulation;

#[test]
fn front_follows_martin_moyce() {
    let _petsc = common::init();
    let scene = common::load("dam_break.toml");
    let tank = scene.boxes[0].max[0];
    let wall_top = scene.boxes[0].max[1];
    let reference = runout::reference::read_xy_csv(&common::reference("martin_moyce_1952_n1_front.csv")).unwrap();
    let mut sim = Simulation::<2>::new(scene).unwrap();
    let measured = runout::reference::measure(&mut sim, ReferenceKind::MartinMoyceFront, Some(&reference)).unwrap();
    let worst = measured.error;
    let rows: Vec<String> = measured
        .samples
        .iter()
        .map(|(t, z, z_ref)| format!("T={t:.2} Z_ref={z_ref:.2} Z={z:.3} ({:+.1} %)", 100.0 * (z - z_ref) / z_ref))
        .collect();
    println!("dam break ({} fluid particles, {} steps):\n  {}", sim.particles.n_fluid, sim.step, rows.join("\n  "));
    // The front is the single leading particle of a toe one or two particles thick, so
    // at a/20 it moves with every detail of the toe (measured: 3.6 % worst with an
    // uncapped wall repulsion whose kicks dragged the toe, 10.9 % with the capped one).
    // SPH without the experiment's gate runs ahead; 12 % bounds that at this resolution.
    common::record(
        "Dam break",
        "worst front error, 1 <= T <= 3, dx = a/20",
        format!("{:.1} %", 100.0 * worst),
        "Martin & Moyce (1952)",
        "< 12 %",
    );
    assert!(worst < 0.12, "front error {worst} for 1 <= T <= 3");
    // Walls never leak: no fluid below the floor or inside a side wall (a splash may
    // fly over the top of the tank).
    let p = &sim.particles;
    for i in 0..p.n_fluid {
        let inside_walls = p.x[i][1] > wall_top || (p.x[i][0] > 0.0 && p.x[i][0] < tank);
        assert!(p.x[i][1] > 0.0 && inside_walls, "fluid particle {i} in a wall at ({}, {})", p.x[i][0], p.x[i][1]);
    }
}
