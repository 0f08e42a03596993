//! Planar granular column collapse against the experiments:
//! `cases/granular_collapse.toml` (dry glass beads, mu(I), the friction reading the
//! overburden) at CI size, against the run-out laws Lube et al. (2005) fitted to their
//! experiments (data/reference/granular_collapse_laws.csv). bench/collapse.py runs the
//! whole study (six aspect ratios, H0/dx = 20 and 40, four yield-law variants) for
//! docs/VALIDATION.md.
mod common;

use runout::output::summary::RestCriterion;
use runout::scene::Scene;
use runout::simulation::Simulation;

const H0: f64 = 0.1;
const G: f64 = 9.81;

/// The case with a column of aspect ratio a = H0 / L0 at H0 / dx = `res`, in a box long
/// enough for its run-out, with `extra` overrides.
fn collapse(a: f64, res: f64, extra: &[&str]) -> Scene {
    let l0 = H0 / a;
    let end = l0 * (2.0 + 2.5 * a) + 0.1;
    let mut sets = vec![
        format!("resolution.dx={}", H0 / res),
        format!("fluid_block=[{{min=[0.0, 0.0], max=[{l0}, {H0}]}}]"),
        format!("box=[{{min=[0.0, 0.0], max=[{end}, {}], sides=[\"left\", \"right\", \"bottom\"]}}]", 2.0 * H0),
    ];
    sets.extend(extra.iter().map(|s| s.to_string()));
    Scene::from_file_with(&common::case("granular_collapse.toml"), &sets).expect("collapse scene").0
}

/// The published law for `geometry` ("planar" or "axisymmetric") at a: prefactor
/// a^exponent of the regime holding a, read from the reference data.
fn law(geometry: &str, a: f64) -> f64 {
    let text = std::fs::read_to_string(common::reference("granular_collapse_laws.csv")).unwrap();
    let num = |s: &str| s.parse::<f64>().unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .find(|r| r[0] == geometry && num(r[2]) <= a && a <= num(r[3]))
        .map(|r| num(r[4]) * a.powf(num(r[5])))
        .unwrap_or_else(|| panic!("no {geometry} regime of the law holds a = {a}"))
}

/// The front of the deposit's connected body along a distance (x, or the radius): the
/// largest distance reached from the column through gaps of at most 2h = 4 dx, plus dx/2
/// (a grain thrown ahead does not count).
fn connected_front(mut distances: Vec<f64>, dx: f64) -> f64 {
    distances.sort_by(f64::total_cmp);
    let reach = distances.windows(2).find(|w| w[1] - w[0] > 4.0 * dx).map_or(*distances.last().unwrap(), |w| w[0]);
    reach + 0.5 * dx
}

/// Runs until the rest criterion holds (checked every 0.05 s, as the cases' frames, and
/// dropping the kept solver state there as `runout run` does, so the numbers are the
/// cases'), at most to `t_max`: the time it came to rest.
fn run_to_rest<const D: usize>(sim: &mut Simulation<D>, t_max: f64) -> Option<f64> {
    let rest = RestCriterion::new(G, H0);
    let mut speeds = vec![[0.0, sim.bulk_speed()]];
    let mut stopped = None;
    while sim.time < t_max - 1e-9 && stopped.is_none() {
        let next = sim.time + 0.05;
        common::run_to(sim, next);
        sim.start_afresh();
        speeds.push([sim.time, sim.bulk_speed()]);
        stopped = rest.stop_time(&speeds);
    }
    stopped
}

/// Runs the planar collapse to rest, at most to `t_max`: the time it came to rest, and
/// (L_inf - L0) / L0 then, of the connected body and of the furthest particle.
fn run_out(a: f64, res: f64, extra: &[&str], t_max: f64) -> (Option<f64>, f64, f64) {
    let mut sim = Simulation::<2>::new(collapse(a, res, extra)).unwrap();
    let stopped = run_to_rest(&mut sim, t_max);
    let (l0, dx) = (H0 / a, sim.particles.spacing);
    let xs: Vec<f64> = sim.particles.x[..sim.particles.n_fluid].iter().map(|x| x[0]).collect();
    let furthest = xs.iter().copied().fold(f64::MIN, f64::max) + 0.5 * dx;
    (stopped, (connected_front(xs, dx) - l0) / l0, (furthest - l0) / l0)
}

#[test]
fn collapses_come_to_rest_on_the_published_run_out_law_in_both_regimes() {
    // The case under the default form: overburden, pressure increment, and the floor a
    // Coulomb bed at mu_s. Measured (bench/collapse.py, the connected front):
    //   a = 1: 1.53, 1.31, 1.65 at H0/dx = 20, 40, 80 against Lube's 1.20: the glass
    //          beads' linear regime runs further than the law (a target missed);
    //   a = 4: 5.75 at H0/dx = 20 against 4.79.
    // On the paper's no-slip floor with the overburden's basal friction (the case before
    // the default form): a = 1 1.42, 1.46, 1.74; a = 4 3.98, 5.43, 4.93 (to 3 % of the law
    // at 80, whose exponent over a = 3-6 there, 0.67, is the law's 2/3).
    // At CI size: a = 4 within 25 % of the law; a = 1 beyond it, by less than 30 %.
    let _petsc = common::init();
    let mut rows = Vec::new();
    for (a, lo, hi) in [(1.0, 1.0, 1.3), (4.0, 0.75, 1.25)] {
        let (stopped, got, _) = run_out(a, 20.0, &[], 2.5);
        let want = law("planar", a);
        rows.push(format!("a = {a}: run-out {got:.2} (Lube et al. 2005: {want:.2}), at rest at {stopped:?} s"));
        common::record(
            "Planar granular collapse",
            &format!("run-out (L - L0) / L0, a = {a}, H0/dx = 20"),
            format!("{got:.2}"),
            &format!("Lube et al. (2005): {want:.2}"),
            &format!("{lo}-{hi} x the law"),
        );
        assert!(stopped.is_some(), "a = {a}: not at rest by 2.5 s");
        assert!((lo..hi).contains(&(got / want)), "a = {a}: run-out {got:.3} against the law's {want:.3}");
    }
    println!("granular collapse, H0/dx = 20: {}", rows.join("; "));
}

#[test]
fn a_granular_column_on_the_solved_pressure_never_stops() {
    // The paper's yield pressure: a free surface and a thinning front have p = 0 and so
    // no friction at all; the deposit spreads on, in patches, to the box's end (measured:
    // 0.44 m by 4 s at a = 2, where the overburden's comes to rest at 0.18 m by 1.1 s).
    // Both on the paper's no-slip bed (`form = "paper"`), so that only the yield pressure
    // differs: the rest form's Coulomb bed stops even the solved pressure's column
    // (at 0.95 s).
    let _petsc = common::init();
    let (stopped, _, solved) = run_out(2.0, 20.0, &["form=\"paper\"", "fluid.rheology.yield_pressure=\"solved\""], 2.0);
    let (rest, _, overburden) = run_out(2.0, 20.0, &["form=\"paper\""], 2.0);
    println!("a = 2, furthest grain: solved {solved:.2} (rest {stopped:?}), overburden {overburden:.2} (rest {rest:?})");
    assert!(stopped.is_none() && rest.is_some(), "solved at rest {stopped:?}, overburden {rest:?}");
    assert!(solved > 1.5 * overburden, "solved {solved:.2}, overburden {overburden:.2}");
}

#[test]
fn an_axisymmetric_collapse_in_3d_spreads_as_the_experiments_and_stays_round() {
    // cases/granular_collapse_3d.toml as shipped (the default form: the floor a Coulomb
    // bed at mu_s): a = 1, H0/dx = 10. Measured: at rest at 1.0 s, (R_inf - R0)/R0 = 1.13
    // (Lube et al. 2004: 1.24, -9 %), the front in eight 45-degree sectors within
    // 1.13-1.13 (on the no-slip floor: 1.11, sectors 1.09-1.11).
    let _petsc = common::init();
    let scene = Scene::from_file(&common::case("granular_collapse_3d.toml")).unwrap();
    let r0 = scene.fluid_blocks[0].max[0];
    let mut sim = Simulation::<3>::new(scene).unwrap();
    let stopped = run_to_rest(&mut sim, 2.0);
    let p = &sim.particles;
    // The front of the connected body along the radius, overall and in eight sectors.
    let front = |keep: &dyn Fn(f64) -> bool| {
        let rs: Vec<f64> = p.x[..p.n_fluid].iter().filter(|x| keep(x[1].atan2(x[0]))).map(|x| x[0].hypot(x[1])).collect();
        (connected_front(rs, p.spacing) - r0) / r0
    };
    let got = front(&|_| true);
    let sectors: Vec<f64> = (0..8)
        .map(|k| {
            let lo = -std::f64::consts::PI + k as f64 * std::f64::consts::FRAC_PI_4;
            front(&move |ang: f64| (lo..lo + std::f64::consts::FRAC_PI_4).contains(&ang))
        })
        .collect();
    let (lo, hi) = sectors.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &s| (a.min(s), b.max(s)));
    let want = law("axisymmetric", 1.0);
    println!("3D collapse, a = 1: run-out {got:.2} (Lube et al. 2004: {want:.2}), sectors {lo:.2}-{hi:.2}, at rest {stopped:?} s");
    common::record(
        "Axisymmetric granular collapse, 3D",
        "run-out (R - R0) / R0, a = 1, H0/dx = 10",
        format!("{got:.2}"),
        &format!("Lube et al. (2004): {want:.2}"),
        "within 15 %",
    );
    assert!(stopped.is_some(), "not at rest by 2 s");
    assert!((got / want - 1.0).abs() < 0.15, "run-out {got:.3} against the law's {want:.3}");
    assert!(hi - lo < 0.05 * got, "the deposit is not round: sectors {lo:.3} to {hi:.3}");
}

#[test]
fn a_cylinder_is_laid_out_round_in_3d_and_refused_in_2d() {
    let _petsc = common::init();
    let scene = Scene::from_file(&common::case("granular_collapse_3d.toml")).unwrap();
    let sim = Simulation::<3>::new(scene).unwrap();
    let p = &sim.particles;
    // R0 = 0.1 m, H0 = 0.1 m at dx = 1 cm: pi R0^2 H0 / dx^3 = 3,142 lattice sites.
    assert!(p.x[..p.n_fluid].iter().all(|x| x[0].hypot(x[1]) <= 0.1));
    assert!((p.n_fluid as f64 / (std::f64::consts::PI * 1000.0) - 1.0).abs() < 0.02, "{} fluid particles", p.n_fluid);
    let e = Scene::from_file_with(
        &common::case("granular_collapse.toml"),
        &["fluid_block=[{min=[0.0, 0.0], max=[0.05, 0.1], shape=\"cylinder\"}]".to_string()],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("fluid_block[0].shape") && e.contains("3D"), "{e}");
}
