//! Terrain profiles and release zones: particles start above the terrain, never cross
//! it, and a bad release zone is refused with its key.
mod common;

use runout::scene::Scene;
use runout::simulation::Simulation;

#[test]
fn release_flows_down_the_profile_without_crossing_it() {
    let _petsc = common::init();
    let scene = common::load("slope_release.toml");
    let profile = scene.profile.clone().expect("terrain loaded");
    let mut sim = Simulation::new(scene).unwrap();
    let p = &sim.particles;
    assert!(p.n_fluid > 100 && p.n_wall() > 500, "{} fluid, {} wall", p.n_fluid, p.n_wall());
    let front0 = sim.front();
    let mut max_below: f64 = 0.0;
    for _ in 0..10 {
        let t = sim.time + 0.1;
        common::run_to(&mut sim, t);
        let p = &sim.particles;
        for i in 0..p.n_fluid {
            if let Some(zt) = profile.elevation(p.x[i]) {
                max_below = max_below.max(zt - p.z[i]);
            }
        }
    }
    let p = &sim.particles;
    println!("slope release: {} fluid, {} wall particles, {} steps, front {:.3} -> {:.3} m, deepest below terrain {:.4} m", p.n_fluid, p.n_wall(), sim.step, front0, sim.front(), max_below);
    assert!(max_below < 0.5 * p.spacing, "a fluid particle went {max_below} m below the terrain");
    assert!(sim.front() > front0 + 0.2, "the release moves down the slope");
}

#[test]
fn release_under_the_terrain_is_refused() {
    let text = std::fs::read_to_string(common::case("slope_release.toml"))
        .unwrap()
        .replace("polygon = [[0.05, 1.17], [0.5, 0.9], [0.5, 1.1], [0.05, 1.37]]", "polygon = [[2.5, -0.5], [3.5, -0.5], [3.0, -0.1]]");
    let e = Scene::from_str(&text, "under.toml").unwrap_err().to_string();
    assert!(e.contains("release[0].polygon") && e.contains("under the terrain"), "{e}");
    let text = std::fs::read_to_string(common::case("slope_release.toml")).unwrap().replace("[[0.0, 1.2], [2.0, 0.0], [5.0, 0.0]]", "[[0.0, 1.2], [2.0, 0.0], [1.0, 0.0]]");
    let e = Scene::from_str(&text, "unsorted.toml").unwrap_err().to_string();
    assert!(e.contains("terrain") && e.contains("increase strictly"), "{e}");
    let text = std::fs::read_to_string(common::case("slope_release.toml")).unwrap().replace("polygon = [[0.05, 1.17]", "polygon = [[-1.0, 1.17]");
    let e = Scene::from_str(&text, "outside.toml").unwrap_err().to_string();
    assert!(e.contains("outside the terrain profile"), "{e}");
}
