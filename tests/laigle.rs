//! Laigle 2007 viscoplastic dam break (the seed's Table 1): Bingham with Mohr-Coulomb
//! yield at eta_max = 1e8 and the paper's fixed dt = 2.5 ms. CI runs it at dx = 1 cm
//! (841 particles); `cases/laigle2007.toml` is the paper's dx = 5 mm.
mod common;

use runout::scene::ViscousScheme;
use runout::simulation::{SimError, Simulation};

#[test]
fn laigle_runs_at_the_papers_dt_and_comes_to_rest() {
    let _petsc = common::init();
    let mut scene = common::load("laigle2007.toml");
    assert_eq!(scene.time.dt, Some(0.0025));
    assert_eq!(scene.fluid.model().eta_max(), 1e8);
    scene.resolution.dx = 0.01;
    let h0 = scene.fluid_blocks[0].max[1];
    let t_ref = (h0 / 9.81f64).sqrt();
    let mut sim = Simulation::<2>::new(scene).unwrap();
    let mut rows = Vec::new();
    let (mut ke_peak, mut ke_last) = (0.0f64, 0.0);
    let mut front_t15 = 0.0;
    for k in 1..=40 {
        let t_target = k as f64 * 0.5 * t_ref;
        while sim.time < t_target - 1e-9 {
            let r = sim.advance(f64::INFINITY).expect("every step converges");
            assert!(r.viscous_iterations > 0);
        }
        let ke = sim.kinetic_energy();
        ke_peak = ke_peak.max(ke);
        ke_last = ke;
        let x = sim.front() / h0;
        if k == 30 {
            front_t15 = x;
        }
        if k % 4 == 0 {
            rows.push(format!("T={:.0} X={x:.3} KE={ke:.3e}", sim.time / t_ref));
        }
    }
    let front_t20 = sim.front() / h0;
    println!("laigle (dx = 1 cm, {} steps): {}", sim.step, rows.join(", "));
    let p = &sim.particles;
    for i in 0..p.n_fluid {
        assert!(p.v[i][0].is_finite() && p.x[i][1] > 0.0, "particle {i}");
    }
    common::record(
        "Laigle 2007 dam break",
        "front X at T = 20 (T = 15), dx = 1 cm, the paper's form",
        format!("{front_t20:.3} ({front_t15:.3})"),
        "no published numbers",
        "1.5 < X < 3, creep < 0.1",
    );
    assert!(ke_last < 0.01 * ke_peak, "comes to rest: KE {ke_last:.3e} vs peak {ke_peak:.3e}");
    assert!(front_t20 > 1.5 && front_t20 < 3.0, "deposit front X = {front_t20}");
    assert!(front_t20 - front_t15 < 0.1, "front creeps {front_t15} -> {front_t20} from T = 15 to 20");
}

#[test]
fn explicit_viscosity_is_refused_at_the_papers_dt() {
    let _petsc = common::init();
    let mut scene = common::load("laigle2007.toml");
    scene.viscous.scheme = Some(ViscousScheme::Explicit);
    match Simulation::<2>::new(scene) {
        Err(SimError::Setup(msg)) => assert!(msg.contains("viscous limit") && msg.contains("2.5e-3"), "{msg}"),
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("explicit viscosity at dt = 2.5 ms and eta_max = 1e8 must be refused"),
    }
}
