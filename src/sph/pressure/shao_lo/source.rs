//! Right-hand sides of the pressure Poisson equation div(grad P / rho) = s:
//!
//! - `density_invariant` (Shao & Lo 2003, the paper): s = (rho0 - rho*) / (rho0 dt^2).
//!   Each step it converts the whole density error into a velocity correction of size
//!   error * h / dt, so it is noisy at the time steps debris flows use.
//! - `divergence_free` (Cummins & Rudman 1999): s = div u* / dt. Smooth, but the
//!   density error it leaves behind drifts.
//! - `mixed` (Asai et al. 2012, in the spirit of Hu & Adams 2007 / Xu 2009):
//!   s = div u* / dt + alpha (rho0 - rho*) / (rho0 dt^2): the divergence-free source with
//!   a relaxed density-invariant correction that stops the drift.
//!
//! rho* is the raw summation density (see `density`).

use crate::sph::core::density::DensityField;
use crate::sph::core::kernel::CubicSpline;
use crate::sph::core::neighbours::NeighbourList;
use crate::sph::core::particles::Particles;
use crate::sph::core::space::Vector;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceKind {
    DensityInvariant,
    DivergenceFree,
    Mixed,
}

#[derive(Debug, Clone, Copy)]
pub struct SourceTerm {
    pub kind: SourceKind,
    /// alpha of the mixed source.
    pub relaxation: f64,
}

impl SourceTerm {
    /// s_i for every fluid particle (surface particles included; their rows are dropped).
    /// `gravity` is needed because the walls' hydrostatic mirror in the PPE already
    /// carries gravity: the divergence sees the walls moving with the fluid's dt g, which
    /// removes gravity's part of u* at the walls (see `simulation`).
    // The step's state is passed piecewise: the stages share no context struct.
    #[allow(clippy::too_many_arguments)]
    pub fn compute<const D: usize>(
        &self,
        p: &Particles<D>,
        nl: &NeighbourList,
        k: &CubicSpline<D>,
        density: &DensityField,
        rho0: f64,
        gravity: &Vector<D>,
        dt: f64,
    ) -> Vec<f64> {
        let wall_velocity = gravity * dt;
        let inv_dt2 = 1.0 / (dt * dt);
        let density_term = |i: usize| (rho0 - density.raw[i]) / rho0 * inv_dt2;
        match self.kind {
            SourceKind::DensityInvariant => (0..p.n_fluid).into_par_iter().map(density_term).collect(),
            SourceKind::DivergenceFree => (0..p.n_fluid).into_par_iter().map(|i| divergence(p, nl, k, wall_velocity, i) / dt).collect(),
            SourceKind::Mixed => {
                let a = self.relaxation_of_step(p, k.h, dt);
                (0..p.n_fluid).into_par_iter().map(|i| divergence(p, nl, k, wall_velocity, i) / dt + a * density_term(i)).collect()
            }
        }
    }

    /// The Courant number alpha was calibrated at (the paper's CFL 0.1).
    const CALIBRATED_COURANT: f64 = 0.1;
    /// The largest scaled alpha (a scene's own larger alpha stands): a quarter of the
    /// density error per step. With none, a thin sheet falling down a cliff
    /// (tests/hard_cases.rs) drove a particle 4 dx into the cliff at alpha 0.31.
    const MAX_RELAXATION: f64 = 0.25;

    /// alpha for this step: the scene's, times (C / 0.1)^2 for a step whose Courant
    /// number C = u_max dt / h is above 0.1, capped at `MAX_RELAXATION`. The
    /// first-order projection's density error per step grows as C^2, and the error that
    /// stays is what a step makes over the share alpha that a step removes: alpha ~ C^2 holds it at the calibrated
    /// level whatever the CFL. (Linear in C it rose: SPlisHSPlasH's dam break at 5,041
    /// particles, CFL 0.25, mean compression 0.090 % against 0.066 % with C^2 and 0.068 %
    /// at CFL 0.1.) At rest alpha stays the scene's: a larger one makes a resting 3D tank
    /// jitter (alpha = 0.1 at dt = 2 ms: max |u| 1.6e-3 sqrt(gH) against 4.4e-4).
    fn relaxation_of_step<const D: usize>(&self, p: &Particles<D>, h: f64, dt: f64) -> f64 {
        // Under mpirun the ghosts hold copies of u*: the largest over every rank's is the largest.
        let u_max = crate::petsc::mpi::reduce(p.max_speed(), crate::petsc::mpi::Op::Max);
        (self.relaxation * (u_max * dt / h / Self::CALIBRATED_COURANT).max(1.0).powi(2)).min(Self::MAX_RELAXATION.max(self.relaxation))
    }
}

/// div u_i = sum_j (m / rho_j) (u_j - u_i) . grad_i W_ij.
fn divergence<const D: usize>(p: &Particles<D>, nl: &NeighbourList, k: &CubicSpline<D>, wall_velocity: Vector<D>, i: usize) -> f64 {
    let nf = p.n_fluid;
    let mut d = 0.0;
    for pair in p.pairs(nl, k, i) {
        let j = pair.j;
        let vj = if j < nf { p.v[j] } else { wall_velocity + p.v[j] };
        d += p.mass / p.density[j] * (vj - p.v[i]).dot(&pair.grad());
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    fn moving<const D: usize>(speed: f64) -> Particles<D> {
        let mut u = Vector::<D>::zeros();
        u[0] = speed;
        Particles {
            x: vec![Vector::zeros(); 2],
            v: vec![u, Vector::zeros()],
            pressure: vec![0.0; 2],
            density: vec![1000.0; 2],
            n_fluid: 2,
            mass: 1.0,
            spacing: 0.01,
            periods: [None; D],
            wall_surface: Vec::new(),
        }
    }

    #[test]
    fn relaxation_follows_the_steps_courant_number_above_the_calibrated_one() {
        let s = SourceTerm { kind: SourceKind::Mixed, relaxation: 0.05 };
        let (h, dt) = (0.02, 1e-3);
        // Courant numbers 0, 0.05, 0.1: the scene's alpha.
        for speed in [0.0, 1.0, 2.0] {
            assert!((s.relaxation_of_step(&moving::<2>(speed), h, dt) - 0.05).abs() < 1e-15, "u = {speed}");
        }
        // 0.2: 4 alpha, in 2D and 3D alike.
        assert!((s.relaxation_of_step(&moving::<2>(4.0), h, dt) - 0.2).abs() < 1e-12);
        assert!((s.relaxation_of_step(&moving::<3>(4.0), h, dt) - 0.2).abs() < 1e-12);
        // Capped at a quarter of the density error per step; a scene's larger alpha stands.
        assert_eq!(s.relaxation_of_step(&moving::<2>(1000.0), h, dt), 0.25);
        let strong = SourceTerm { kind: SourceKind::Mixed, relaxation: 0.5 };
        assert_eq!(strong.relaxation_of_step(&moving::<2>(1000.0), h, dt), 0.5);
    }
}
