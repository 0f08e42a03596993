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
    let mut sim = Simulation::<2>::new(scene).unwrap();
    let p = &sim.particles;
    assert!(p.n_fluid > 100 && p.n_wall() > 500, "{} fluid, {} wall", p.n_fluid, p.n_wall());
    let front0 = sim.front();
    let mut max_below: f64 = 0.0;
    for _ in 0..10 {
        let t = sim.time + 0.1;
        common::run_to(&mut sim, t);
        let p = &sim.particles;
        for i in 0..p.n_fluid {
            if let Some(zt) = profile.elevation(p.x[i][0]) {
                max_below = max_below.max(zt - p.x[i][1]);
            }
        }
    }
    let p = &sim.particles;
    println!(
        "slope release: {} fluid, {} wall particles, {} steps, front {:.3} -> {:.3} m, deepest below terrain {:.4} m",
        p.n_fluid,
        p.n_wall(),
        sim.step,
        front0,
        sim.front(),
        max_below
    );
    assert!(max_below < 0.5 * p.spacing, "a fluid particle went {max_below} m below the terrain");
    assert_eq!(sim.lost_particles(), 0, "no particle leaks out where the terrain meets the back wall");
    assert!(sim.front() > front0 + 0.2, "the release moves down the slope");
}

#[test]
fn release_under_the_terrain_is_refused() {
    let text = std::fs::read_to_string(common::case("slope_release.toml"))
        .unwrap()
        .replace("polygon = [[0.05, 1.17], [0.5, 0.9], [0.5, 1.1], [0.05, 1.37]]", "polygon = [[2.5, -0.5], [3.5, -0.5], [3.0, -0.1]]");
    let e = Scene::from_str(&text, "under.toml").unwrap_err().to_string();
    assert!(e.contains("release[0].polygon") && e.contains("under the terrain"), "{e}");
    let text = std::fs::read_to_string(common::case("slope_release.toml"))
        .unwrap()
        .replace("[[-0.1, 1.26], [2.0, 0.0], [5.0, 0.0]]", "[[-0.1, 1.26], [2.0, 0.0], [1.0, 0.0]]");
    let e = Scene::from_str(&text, "unsorted.toml").unwrap_err().to_string();
    assert!(e.contains("terrain") && e.contains("increase strictly"), "{e}");
    let text =
        std::fs::read_to_string(common::case("slope_release.toml")).unwrap().replace("polygon = [[0.05, 1.17]", "polygon = [[-1.0, 1.17]");
    let e = Scene::from_str(&text, "outside.toml").unwrap_err().to_string();
    assert!(e.contains("outside the terrain profile"), "{e}");
}

/// A release between pre- and post-failure profiles: a 0.3 m thick layer on the slope
/// of `slope_release.toml`, given inline.
fn layered_scene(pre: &str) -> String {
    std::fs::read_to_string(common::case("slope_release.toml"))
        .unwrap()
        .replace("polygon = [[0.05, 1.17], [0.5, 0.9], [0.5, 1.1], [0.05, 1.37]]", &format!("pre_failure_points = {pre}"))
}

#[test]
fn release_between_pre_and_post_failure_profiles() {
    // The layer's top lies 0.3 m (measured vertically) above the bed for x in [0.1, 0.6].
    let scene = Scene::from_str(
        &layered_scene("[[0.0, 1.2], [0.1, 1.14], [0.1001, 1.44], [0.6, 1.14], [0.6001, 0.84], [2.0, 0.0], [5.0, 0.0]]"),
        "layer.toml",
    )
    .unwrap();
    let _petsc = common::init();
    let sim = Simulation::<2>::new(scene).unwrap();
    let p = &sim.particles;
    let area = p.n_fluid as f64 * p.spacing * p.spacing;
    // 0.5 m x 0.3 m, less the dx/2 the fluid keeps clear of the bed along the slope.
    let expect = 0.5 * 0.3 - 0.5 * p.spacing * 0.5 * (1.0f64 + 0.6f64.powi(2)).sqrt();
    println!("release between profiles: {} particles, area {area:.4} m^2 (expected {expect:.4})", p.n_fluid);
    assert!((area - expect).abs() < 0.05 * expect, "area {area} vs {expect}");
    for i in 0..p.n_fluid {
        assert!(p.x[i][0] > 0.1 && p.x[i][0] < 0.6, "x = {}", p.x[i][0]);
    }
}

#[test]
fn pre_failure_release_errors_name_the_key() {
    // Entirely under the terrain.
    let e = Scene::from_str(&layered_scene("[[0.0, 1.0], [2.0, -0.2], [5.0, -0.5]]"), "under.toml").unwrap_err().to_string();
    assert!(e.contains("release[0].pre_failure") && e.contains("under the terrain"), "{e}");
    // A release that needs a terrain to fill down to.
    let no_terrain = layered_scene("[[0.0, 1.5], [1.0, 1.5]]").replace("[terrain]\npoints = [[-0.1, 1.26], [2.0, 0.0], [5.0, 0.0]]", "");
    let e = Scene::from_str(&no_terrain, "bare.toml").unwrap_err().to_string();
    assert!(e.contains("release[0]") && e.contains("needs a [terrain]"), "{e}");
    // Both forms at once.
    let both = layered_scene("[[0.0, 1.5], [1.0, 1.5]]")
        .replace("pre_failure_points", "polygon = [[0.05, 1.17], [0.5, 0.9], [0.5, 1.1]]\npre_failure_points");
    let e = Scene::from_str(&both, "both.toml").unwrap_err().to_string();
    assert!(e.contains("exactly one of `polygon`, `pre_failure`"), "{e}");
    // A missing CSV names the file.
    let missing =
        layered_scene("[[0.0, 1.5], [1.0, 1.5]]").replace("pre_failure_points = [[0.0, 1.5], [1.0, 1.5]]", "pre_failure = \"nowhere.csv\"");
    let e = Scene::from_str(&missing, "missing.toml").unwrap_err().to_string();
    assert!(e.contains("nowhere.csv"), "{e}");
}

#[test]
fn gully_scenes_are_reconstructed_at_the_papers_scale() {
    // The seed: Bayi 5,177 fluid particles at dx = 3 m, Wenjia 4,126.
    for (name, paper) in [("bayi_gully.toml", 5177.0), ("wenjia_gully.toml", 4126.0)] {
        let scene = common::load(name);
        assert_eq!(scene.resolution.dx, 3.0);
        let n = scene.releases.iter().map(|r| r.sites(3.0, scene.profile.as_ref()).len()).sum::<usize>() as f64;
        println!("{name}: {n} fluid particles (paper {paper})");
        assert!((n - paper).abs() < 0.06 * paper, "{name}: {n} fluid particles vs the paper's {paper}");
        let t = scene.profile.as_ref().unwrap();
        let (x0, x1) = t.x_range();
        assert!(x1 - x0 > 2500.0, "{name}: the profile spans {} m", x1 - x0);
    }
}
