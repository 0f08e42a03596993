//! Reference solutions a scene can name in `[reference]`, and the error of a run against
//! them (used by `runout study` and the validation tests):
//!
//! - `martin_moyce_front`: the dam-break front Z = x/a against T = t sqrt(g/a) from the
//!   experiment's CSV (`data`); error = the worst |Z - Z_ref| / Z_ref for 1 <= T <= 3;
//! - `poiseuille_startup`: the Morris et al. (1997) series solution of plane Poiseuille
//!   start-up; error = max |u - u_exact| / u_max over the particles at the scene's end;
//! - `bingham_poiseuille`: the steady Bingham plane Poiseuille profile with its plug;
//!   error = max |u - u_exact| / u_plug over the particles at the scene's end.

pub mod keys;

use crate::rheology::Rheology;
use crate::scene::{ReferenceKind, Scene};
use crate::simulation::{SimError, Simulation};
use std::f64::consts::PI;
use std::path::Path;

/// u(z, t) of plane Poiseuille start-up between plates at z = 0 and l, body force f,
/// kinematic viscosity nu (Morris, Fox & Zhu 1997, eq. 21).
pub fn poiseuille_startup(z: f64, t: f64, f: f64, nu: f64, l: f64) -> f64 {
    let mut u = f / (2.0 * nu) * z * (l - z);
    for n in 0..200 {
        let k = (2 * n + 1) as f64;
        u -= 4.0 * f * l * l / (nu * PI.powi(3) * k.powi(3)) * (PI * z * k / l).sin() * (-(k * k) * PI * PI * nu * t / (l * l)).exp();
    }
    u
}

/// Steady Bingham plane Poiseuille velocity between plates at z = 0 and l under the
/// stress gradient g = rho f: unyielded plug |z - l/2| < tau_y / g moving at
/// g (l/2 - s0)^2 / (2 eta), and sheared layers outside it.
pub fn bingham_poiseuille(z: f64, g: f64, tau_y: f64, eta: f64, l: f64) -> f64 {
    let s0 = (tau_y / g).min(0.5 * l);
    let s = (z - 0.5 * l).abs().max(s0);
    (0.5 * g * (0.25 * l * l - s * s) - tau_y * (0.5 * l - s)) / eta
}

/// (x, y) rows of a CSV with '#' comments and one header line.
pub fn read_xy_csv(path: &Path) -> Result<Vec<(f64, f64)>, String> {
    let text = crate::output::files::read_input(path, "reference data", crate::output::files::MAX_INPUT_BYTES)?;
    let mut rows = Vec::new();
    for (k, line) in text.lines().enumerate().filter(|(_, l)| !l.starts_with('#') && !l.trim().is_empty()).skip(1) {
        let mut it = line.split(',').map(|v| v.trim().parse::<f64>());
        match (it.next(), it.next()) {
            (Some(Ok(x)), Some(Ok(y))) => rows.push((x, y)),
            _ => return Err(format!("{}:{}: expected two numbers, found {line:?}", path.display(), k + 1)),
        }
    }
    Ok(rows)
}

/// A run's error against its scene's reference, with what was measured.
#[derive(Debug, Clone)]
pub struct Measured {
    pub error: f64,
    pub what: String,
    /// (reference time, value, reference value) where the reference is a time series.
    pub samples: Vec<(f64, f64, f64)>,
}

/// Runs `sim` (fresh) as far as its reference needs and returns the error. `data` is
/// the reference CSV for `martin_moyce_front`, resolved by the caller.
pub fn measure(sim: &mut Simulation<2>, kind: ReferenceKind, data: Option<&[(f64, f64)]>) -> Result<Measured, SimError> {
    // Each arm reads what it needs from the scene before the run borrows `sim`.
    let scene = &sim.scene;
    match kind {
        ReferenceKind::MartinMoyceFront => {
            let block = &scene.fluid_blocks[0];
            let (x0, a) = (block.min[0], block.max[0] - block.min[0]);
            let g = scene.gravity[1].abs();
            let t_scale = (a / g).sqrt();
            let reference = data.ok_or_else(|| SimError::Setup("martin_moyce_front needs reference.data".into()))?;
            let end = scene.time.end;
            let mut worst: f64 = 0.0;
            let mut samples = Vec::new();
            // Every reference time is visited, those outside 1 <= T <= 3 too: the steps
            // land on them, so skipping some would change the run.
            for &(t_ref, z_ref) in reference {
                let t = t_ref * t_scale;
                if t > end + 1e-9 {
                    break;
                }
                run_to(sim, t)?;
                let z = (sim.front() - x0) / a;
                samples.push((t_ref, z, z_ref));
                if (1.0..=3.0).contains(&t_ref) {
                    worst = worst.max(((z - z_ref) / z_ref).abs());
                }
            }
            Ok(Measured { error: worst, what: "worst front error |Z - Z_ref| / Z_ref, 1 <= T <= 3".into(), samples })
        }
        ReferenceKind::PoiseuilleStartup => {
            let (f, nu, l, end) = (scene.gravity[0], scene.fluid.viscosity / scene.fluid.density, channel_width(scene), scene.time.end);
            let u_max = f * l * l / (8.0 * nu);
            run_to(sim, end)?;
            let p = &sim.particles;
            let error =
                (0..p.n_fluid).map(|i| (p.v[i][0] - poiseuille_startup(p.x[i][1], sim.time, f, nu, l)).abs()).fold(0.0, f64::max) / u_max;
            Ok(Measured { error, what: format!("max |u - u_exact| / u_max at t = {end} s"), samples: Vec::new() })
        }
        ReferenceKind::BinghamPoiseuille => {
            let Some(Rheology::Bingham { viscosity: eta, yield_stress, .. }) = scene.fluid.rheology else {
                return Err(SimError::Setup("bingham_poiseuille needs a Bingham fluid with a yield stress".into()));
            };
            let tau_y =
                yield_stress.yield_stress.ok_or_else(|| SimError::Setup("bingham_poiseuille needs fluid.rheology.yield_stress".into()))?;
            let (g, l, end) = (scene.fluid.density * scene.gravity[0], channel_width(scene), scene.time.end);
            let u_plug = bingham_poiseuille(0.5 * l, g, tau_y, eta, l);
            run_to(sim, end)?;
            let p = &sim.particles;
            let error =
                (0..p.n_fluid).map(|i| (p.v[i][0] - bingham_poiseuille(p.x[i][1], g, tau_y, eta, l)).abs()).fold(0.0, f64::max) / u_plug;
            Ok(Measured { error, what: format!("max |u - u_exact| / u_plug at t = {end} s"), samples: Vec::new() })
        }
    }
}

fn channel_width(scene: &Scene) -> f64 {
    let b = &scene.fluid_blocks[0];
    b.max[1] - b.min[1]
}

fn run_to(sim: &mut Simulation<2>, t: f64) -> Result<(), SimError> {
    while sim.time < t - 1e-12 {
        sim.advance(t)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bingham_profile_is_continuous_and_flat_in_the_plug() {
        let (g, tau_y, eta, l) = (8.0, 1.0, 1.0, 1.0);
        // plug speed g (l/2 - s0)^2 / (2 eta) = 8 * 0.375^2 / 2
        assert!((bingham_poiseuille(0.5, g, tau_y, eta, l) - 0.5625).abs() < 1e-12);
        assert!((bingham_poiseuille(0.4, g, tau_y, eta, l) - 0.5625).abs() < 1e-12);
        assert!(bingham_poiseuille(0.0, g, tau_y, eta, l).abs() < 1e-12);
        let s0 = tau_y / g;
        let (a, b) = (bingham_poiseuille(0.5 - s0 - 1e-7, g, tau_y, eta, l), bingham_poiseuille(0.5 - s0 + 1e-7, g, tau_y, eta, l));
        assert!((a - b).abs() < 1e-9);
        // no yield stress: the parabola g z (l - z) / (2 eta)
        assert!((bingham_poiseuille(0.25, g, 0.0, eta, l) - 8.0 * 0.25 * 0.75 / 2.0).abs() < 1e-12);
    }

    #[test]
    fn poiseuille_series_starts_at_rest_and_reaches_the_parabola() {
        assert!(poiseuille_startup(0.5, 0.0, 8.0, 1.0, 1.0).abs() < 1e-3);
        assert!((poiseuille_startup(0.5, 10.0, 8.0, 1.0, 1.0) - 1.0).abs() < 1e-9);
    }
}
